#include "cli_util.h"

#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <stdexcept>
#include <iostream>

namespace rigsolve::cli {

int Fail(const std::string& message) {
  std::cerr << "rigsolve: " << message << "\n";
  return 1;
}

void Warn(const std::string& message) { std::cerr << "rigsolve: warning: " << message << "\n"; }

namespace {
bool SameFile(const std::string& a, const std::string& b) {
  struct stat sa, sb;
  if (stat(a.c_str(), &sa) != 0 || stat(b.c_str(), &sb) != 0) return false;
  return sa.st_dev == sb.st_dev && sa.st_ino == sb.st_ino;
}
}  // namespace

Status CheckOutputPath(const std::string& path, const std::vector<std::string>& extensions,
                       const std::vector<std::string>& inputs) {
  if (path.empty()) return InvalidArgument("the output path is empty");
  if (!extensions.empty()) {
    const std::string ext = Extension(path);
    bool known = false;
    std::string names;
    for (size_t i = 0; i < extensions.size(); ++i) {
      known |= ext == extensions[i];
      names += (i == 0 ? "" : i + 1 == extensions.size() ? " or " : ", ") + extensions[i];
    }
    if (!known) return InvalidArgument(path + ": the output must end in " + names);
  }
  struct stat st;
  if (stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode)) return InvalidArgument(path + ": is a folder, not a file");
  for (const std::string& input : inputs) {
    if (SameFile(path, input)) return InvalidArgument(path + ": refusing to overwrite the input file");
  }
  const size_t slash = path.find_last_of('/');
  const std::string folder = slash == std::string::npos ? "." : slash == 0 ? "/" : path.substr(0, slash);
  if (stat(folder.c_str(), &st) != 0) return NotFound(path + ": the folder " + folder + " does not exist");
  if (!S_ISDIR(st.st_mode)) return InvalidArgument(path + ": " + folder + " is not a folder");
  if (access(folder.c_str(), W_OK) != 0) return IoError(path + ": the folder " + folder + " is not writable");
  return Status::Ok();
}

Status MakeFolders(const std::string& folder) {
  for (size_t at = 1; at <= folder.size(); ++at) {
    if (at != folder.size() && folder[at] != '/') continue;
    const std::string prefix = folder.substr(0, at);
    if (mkdir(prefix.c_str(), 0755) != 0 && errno != EEXIST) {
      return IoError(prefix + ": cannot create folder: " + std::strerror(errno));
    }
  }
  struct stat st;
  if (stat(folder.c_str(), &st) != 0 || !S_ISDIR(st.st_mode)) return IoError(folder + ": is not a folder");
  return Status::Ok();
}

Status WriteFileAtomically(const std::string& path, const std::vector<std::string>& inputs,
                           const std::function<Status(const std::string& temp_path)>& write) {
  for (const std::string& input : inputs) {
    if (SameFile(path, input)) return InvalidArgument(path + ": refusing to overwrite the input file");
  }
  const std::string temp = path + ".tmp." + std::to_string(getpid());
  Status s = write(temp);
  if (s.ok() && std::rename(temp.c_str(), path.c_str()) != 0) {
    s = IoError(path + ": cannot rename the finished output into place: " + std::strerror(errno));
  }
  if (!s.ok()) {
    std::remove(temp.c_str());
    // Name the output the user asked for, not the temporary file.
    std::string message = s.message();
    for (size_t at; (at = message.find(temp)) != std::string::npos;) message.replace(at, temp.size(), path);
    s = Status(s.code(), message);
  }
  return s;
}

Status WriteGlbOutput(const std::string& path, const std::vector<std::string>& inputs, const GltfDocument& doc,
                      const GltfWriteOptions& options, std::vector<Diagnostic>* losses) {
  GltfWriteSummary summary;
  RIGSOLVE_RETURN_IF_ERROR(
      WriteFileAtomically(path, inputs, [&](const std::string& temp) { return WriteGlb(temp, doc, options, &summary); }));
  for (const Diagnostic& loss : summary.losses) Warn(path + ": " + loss.message);
  for (const Diagnostic& repair : summary.repairs) Warn(path + ": " + repair.message);
  if (losses != nullptr) *losses = std::move(summary.losses);
  return Status::Ok();
}

std::vector<Diagnostic> WarnUncarried(const std::string& output, const GltfDocument& source, const std::string& what) {
  std::vector<Diagnostic> parts = GltfUncarriedParts(source);
  size_t targets = 0;
  for (const Mesh& mesh : source.meshes) targets += mesh.primitives.empty() ? 0 : mesh.primitives[0].morph_targets.size();
  if (targets > 0) parts.push_back({"MORPH_TARGETS", std::to_string(targets) + " morph targets (their weights applied to the positions)"});
  for (Diagnostic& part : parts) {
    part.message = "not carried (" + what + "): " + part.message;
    Warn(output + ": " + part.message);
  }
  return parts;
}

Result<double> ParseTime(const std::string& text) {
  try {
    size_t used = 0;
    const double t = std::stod(text, &used);
    if (used != text.size() || !std::isfinite(t)) throw std::invalid_argument(text);
    return t;
  } catch (const std::exception&) {
    return InvalidArgument("time '" + text + "' is not a finite number of seconds");
  }
}

Result<std::vector<double>> ParseTimeRange(const std::string& text) {
  const size_t a = text.find(':'), b = a == std::string::npos ? a : text.find(':', a + 1);
  if (b == std::string::npos) return InvalidArgument("time range '" + text + "' is not A:B:STEP");
  Result<double> start = ParseTime(text.substr(0, a)), end = ParseTime(text.substr(a + 1, b - a - 1)),
                 step = ParseTime(text.substr(b + 1));
  if (!start.ok() || !end.ok() || !step.ok()) return InvalidArgument("time range '" + text + "' is not A:B:STEP with numbers");
  if (!(*step > 0)) return InvalidArgument("time range '" + text + "': STEP must be positive");
  if (*end < *start) return InvalidArgument("time range '" + text + "': B is before A");
  const double n = std::floor((*end - *start) / *step + 1e-9);
  if (n >= 100000) return InvalidArgument("time range '" + text + "' has more than 100000 times");
  std::vector<double> times;
  for (int i = 0; i <= static_cast<int>(n); ++i) times.push_back(*start + i * *step);
  return times;
}

std::string Extension(const std::string& path) {
  const size_t dot = path.find_last_of('.'), slash = path.find_last_of('/');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return "";
  std::string ext = path.substr(dot);
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

std::string FramePath(const std::string& path, int frame) {
  const std::string ext = Extension(path);
  char suffix[32];
  std::snprintf(suffix, sizeof(suffix), "_%04d", frame);
  return path.substr(0, path.size() - ext.size()) + suffix + path.substr(path.size() - ext.size());
}

// One CSV line into fields (RFC 4180 quoting, no embedded newlines); surrounding spaces trimmed.
std::vector<std::string> SplitCsv(const std::string& line) {
  std::vector<std::string> fields(1);
  bool quoted = false;
  for (size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted) {
      if (c == '"' && i + 1 < line.size() && line[i + 1] == '"') {
        fields.back() += '"';
        ++i;
      } else if (c == '"') {
        quoted = false;
      } else {
        fields.back() += c;
      }
    } else if (c == '"') {
      quoted = true;
    } else if (c == ',') {
      fields.emplace_back();
    } else if (c != '\r') {
      fields.back() += c;
    }
  }
  for (std::string& f : fields) {
    const size_t b = f.find_first_not_of(" \t"), e = f.find_last_not_of(" \t");
    f = b == std::string::npos ? "" : f.substr(b, e - b + 1);
  }
  return fields;
}


Result<std::vector<CsvRow>> ReadCsv(const std::string& path, const std::vector<std::string>& header) {
  std::string want;
  for (size_t i = 0; i < header.size(); ++i) want += (i ? "," : "") + header[i];
  std::ifstream in(path);
  if (!in) return NotFound(path + ": cannot open");
  std::string line;
  if (!std::getline(in, line)) return InvalidArgument(path + ": empty file (expected the header " + want + ")");
  std::vector<std::string> got = SplitCsv(line);
  if (!got.empty() && got[0].rfind("\xEF\xBB\xBF", 0) == 0) got[0] = got[0].substr(3);  // UTF-8 BOM
  std::string joined;
  for (size_t i = 0; i < got.size(); ++i) joined += (i ? "," : "") + got[i];
  if (joined != want) return InvalidArgument(path + ":1: the header must be exactly " + want + ", got " + joined);
  std::vector<CsvRow> rows;
  for (int number = 2; std::getline(in, line); ++number) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;  // blank line
    CsvRow row{number, SplitCsv(line)};
    if (row.fields.size() != header.size()) {
      return InvalidArgument(path + ":" + std::to_string(number) + ": expected " + std::to_string(header.size()) +
                             " fields, got " + std::to_string(row.fields.size()));
    }
    rows.push_back(std::move(row));
  }
  return rows;
}

Result<double> ParseNumber(const std::string& text, const std::string& where) {
  try {
    size_t used = 0;
    const double v = std::stod(text, &used);
    if (used != text.size() || !std::isfinite(v)) throw std::invalid_argument(text);
    return v;
  } catch (const std::exception&) {
    return InvalidArgument(where + ": '" + text + "' is not a finite number");
  }
}

}  // namespace rigsolve::cli
