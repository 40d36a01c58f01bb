// OBJ reader and writer. The reader makes two passes over the bytes: the first counts `v` statements and
// the triangles `f` statements will make (checking the limits before anything is allocated), the second
// parses into arrays of exactly that size. Both are plain loops that advance on every step, so any input
// ends in a Status.
#include "rigsolve/io/obj.h"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <new>

#include "atomic_file.h"

namespace rigsolve {
namespace {

constexpr int64_t kMaxIndexable = int64_t{std::numeric_limits<uint32_t>::max()};

bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

// Whitespace-separated tokens of one line.
class Tokens {
 public:
  explicit Tokens(std::string_view line) : rest_(line) {}
  bool Next(std::string_view* token) {
    size_t i = 0;
    while (i < rest_.size() && IsSpace(rest_[i])) ++i;
    size_t j = i;
    while (j < rest_.size() && !IsSpace(rest_[j])) ++j;
    *token = rest_.substr(i, j - i);
    rest_ = rest_.substr(j);
    return !token->empty();
  }

 private:
  std::string_view rest_;
};

// The lines of a text ('\n' ends a line; '\r' counts as white space), comments cut off.
class Lines {
 public:
  explicit Lines(std::string_view text) : text_(text) {
    if (text_.substr(0, 3) == "\xEF\xBB\xBF") pos_ = 3;  // UTF-8 byte-order mark
  }
  bool Next(std::string_view* line) {
    if (pos_ >= text_.size()) return false;
    ++number_;
    size_t end = text_.find('\n', pos_);
    if (end == std::string_view::npos) end = text_.size();
    *line = text_.substr(pos_, end - pos_);
    pos_ = end + 1;
    const size_t hash = line->find('#');
    if (hash != std::string_view::npos) *line = line->substr(0, hash);
    return true;
  }
  int64_t number() const { return number_; }

 private:
  std::string_view text_;
  size_t pos_ = 0;
  int64_t number_ = 0;
};

enum class Statement { kVertex, kFace, kSkipped, kUnknown };

Statement Classify(std::string_view keyword) {
  if (keyword == "v") return Statement::kVertex;
  if (keyword == "f") return Statement::kFace;
  static constexpr std::string_view kSkipped[] = {
      "vt", "vn", "vp", "o", "g", "s", "mg", "usemtl", "mtllib", "l", "p",
      "cstype", "deg", "bmat", "step", "curv", "curv2", "surf", "parm", "trim", "hole", "scrv", "sp", "end", "con",
      "bevel", "c_interp", "d_interp", "lod", "maplib", "usemap", "shadow_obj", "trace_obj", "ctech", "stech"};
  for (std::string_view k : kSkipped) {
    if (keyword == k) return Statement::kSkipped;
  }
  return Statement::kUnknown;
}

// A token fit for a message: at most 24 bytes, bytes outside printable ASCII as \xNN.
std::string Quote(std::string_view token) {
  std::string out = "'";
  for (size_t i = 0; i < token.size() && i < 24; ++i) {
    const unsigned char c = static_cast<unsigned char>(token[i]);
    if (c >= 0x20 && c < 0x7f && c != '\'') {
      out.push_back(static_cast<char>(c));
    } else {
      char hex[8];
      std::snprintf(hex, sizeof(hex), "\\x%02X", c);
      out += hex;
    }
  }
  if (token.size() > 24) out += "...";
  return out + "'";
}

enum class Parsed { kOk, kMalformed, kOutOfRange };

// The whole token as one number: C syntax with an optional '+', no hex; from_chars is locale-free.
template <typename T>
Parsed ParseNumber(std::string_view token, T* out) {
  const char* begin = token.data();
  const char* end = begin + token.size();
  if (begin != end && *begin == '+') {
    ++begin;
    if (begin == end || *begin == '+' || *begin == '-') return Parsed::kMalformed;
  }
  std::from_chars_result r;
  if constexpr (std::is_floating_point_v<T>) {
    r = std::from_chars(begin, end, *out, std::chars_format::general);
  } else {
    r = std::from_chars(begin, end, *out);
  }
  if (r.ptr != end || begin == end) return Parsed::kMalformed;
  if (r.ec == std::errc::result_out_of_range) return Parsed::kOutOfRange;
  return r.ec == std::errc() ? Parsed::kOk : Parsed::kMalformed;
}

class ObjParser {
 public:
  ObjParser(std::string_view text, const std::string& name, const ObjReadOptions& options)
      : text_(text), name_(name), options_(options) {}

  Result<ObjMesh> Parse() {
    if (options_.max_vertices < 0 || options_.max_vertices > kMaxIndexable || options_.max_triangles < 0 ||
        options_.max_triangles > kMaxIndexable) {
      return InvalidArgument(name_ + ": ObjReadOptions limits must be in [0, 2^32 - 1]");
    }
    RIGSOLVE_RETURN_IF_ERROR(Count());
    ObjMesh mesh;
    mesh.positions.resize(num_vertices_, 3);
    mesh.indices.reserve(static_cast<size_t>(num_triangles_) * 3);
    Lines lines(text_);
    std::string_view line, keyword;
    while (lines.Next(&line)) {
      line_ = lines.number();
      Tokens tokens(line);
      if (!tokens.Next(&keyword)) continue;
      switch (Classify(keyword)) {
        case Statement::kVertex: RIGSOLVE_RETURN_IF_ERROR(Vertex(tokens, &mesh)); break;
        case Statement::kFace: RIGSOLVE_RETURN_IF_ERROR(Face(tokens, &mesh)); break;
        case Statement::kSkipped: break;
        case Statement::kUnknown: return At(StatusCode::kDataLoss, "unknown statement " + Quote(keyword) + " (not OBJ)");
      }
    }
    if (seen_vertices_ != num_vertices_) return Status(StatusCode::kInternal, name_ + ": vertex count changed between passes");
    // After the second pass, so that a file that is not OBJ at all says so.
    if (num_vertices_ == 0) return InvalidArgument(name_ + ": no vertices (no 'v' statement)");
    return mesh;
  }

 private:
  // First pass: how many vertices and triangles, against the limits. Allocates nothing.
  Status Count() {
    Lines lines(text_);
    std::string_view line, keyword, token;
    while (lines.Next(&line)) {
      line_ = lines.number();
      Tokens tokens(line);
      if (!tokens.Next(&keyword)) continue;
      const Statement s = Classify(keyword);
      if (s == Statement::kVertex && ++num_vertices_ > options_.max_vertices) {
        return At(StatusCode::kInvalidArgument, "more than " + std::to_string(options_.max_vertices) +
                                                    " vertices, the reader's limit (ObjReadOptions::max_vertices)");
      }
      if (s == Statement::kFace) {
        int64_t corners = 0;
        while (tokens.Next(&token)) ++corners;
        if (corners >= 3 && (num_triangles_ += corners - 2) > options_.max_triangles) {
          return At(StatusCode::kInvalidArgument, "more than " + std::to_string(options_.max_triangles) +
                                                      " triangles, the reader's limit (ObjReadOptions::max_triangles)");
        }
      }
    }
    return Status::Ok();
  }

  Status At(StatusCode code, const std::string& what) const {
    return Status(code, name_ + ":" + std::to_string(line_) + ": " + what);
  }

  Status Vertex(Tokens& tokens, ObjMesh* mesh) {
    auto label = [&] { return "vertex " + std::to_string(seen_vertices_ + 1); };
    double xyz[3] = {0, 0, 0};
    int count = 0;
    std::string_view token;
    while (tokens.Next(&token)) {
      double value = 0;
      const Parsed p = ParseNumber(token, &value);
      if (p == Parsed::kMalformed) return At(StatusCode::kDataLoss, label() + ": " + Quote(token) + " is not a number");
      if (p == Parsed::kOutOfRange) {
        return At(StatusCode::kInvalidArgument, label() + ": " + Quote(token) + " is outside the range of a double");
      }
      if (count < 3) {
        if (!std::isfinite(value)) return At(StatusCode::kInvalidArgument, label() + ": coordinate " + Quote(token) + " is NaN or Inf");
        xyz[count] = value;
      }
      ++count;
    }
    if (count != 3 && count != 4 && count != 6) {
      return At(StatusCode::kDataLoss, label() + ": 'v' with " + std::to_string(count) +
                                           " numbers (expected x y z, x y z w or x y z r g b)");
    }
    if (seen_vertices_ >= num_vertices_) return Status(StatusCode::kInternal, name_ + ": vertex count changed between passes");
    for (int k = 0; k < 3; ++k) mesh->positions(seen_vertices_, k) = xyz[k];
    ++seen_vertices_;
    return Status::Ok();
  }

  Status Face(Tokens& tokens, ObjMesh* mesh) {
    corners_.clear();
    std::string_view token;
    while (tokens.Next(&token)) {
      auto label = [&] { return "face corner " + std::to_string(corners_.size() + 1) + " " + Quote(token); };
      // i, i/t, i//n or i/t/n.
      std::string_view parts[3];
      int num_parts = 0;
      for (size_t start = 0;;) {
        const size_t slash = token.find('/', start);
        if (num_parts == 3) return At(StatusCode::kDataLoss, label() + " is not i, i/t, i//n or i/t/n");
        parts[num_parts++] = token.substr(start, slash == std::string_view::npos ? slash : slash - start);
        if (slash == std::string_view::npos) break;
        start = slash + 1;
      }
      const bool well_formed = !parts[0].empty() && (num_parts == 1 || (num_parts == 2 && !parts[1].empty()) ||
                                                     (num_parts == 3 && !parts[2].empty()));
      if (!well_formed) return At(StatusCode::kDataLoss, label() + " is not i, i/t, i//n or i/t/n");
      int64_t index = 0, ignored = 0;
      const Parsed p = ParseNumber(parts[0], &index);
      if (p == Parsed::kMalformed) return At(StatusCode::kDataLoss, label() + ": vertex index is not an integer");
      if (p == Parsed::kOutOfRange) return At(StatusCode::kOutOfRange, label() + ": vertex index is out of range");
      for (int k = 1; k < num_parts; ++k) {
        if (!parts[k].empty() && ParseNumber(parts[k], &ignored) == Parsed::kMalformed) {
          return At(StatusCode::kDataLoss, label() + ": " + (k == 1 ? "texture" : "normal") + " index is not an integer");
        }
      }
      if (index == 0) return At(StatusCode::kInvalidArgument, label() + ": index 0 (OBJ indices start at 1)");
      if (index > num_vertices_) {
        return At(StatusCode::kOutOfRange, label() + ": index " + std::to_string(index) + " is past the " +
                                               std::to_string(num_vertices_) + " vertices of the file");
      }
      if (index < 0 && seen_vertices_ + index < 0) {
        return At(StatusCode::kOutOfRange, label() + ": relative index " + std::to_string(index) +
                                               " reaches before the first vertex (" + std::to_string(seen_vertices_) +
                                               " defined above this face)");
      }
      corners_.push_back(static_cast<uint32_t>(index > 0 ? index - 1 : seen_vertices_ + index));
    }
    if (corners_.size() < 3) {
      return At(StatusCode::kInvalidArgument, "face with " + std::to_string(corners_.size()) +
                                                  " corners (a face needs at least 3)");
    }
    for (size_t k = 1; k + 1 < corners_.size(); ++k) {
      mesh->indices.insert(mesh->indices.end(), {corners_[0], corners_[k], corners_[k + 1]});
    }
    return Status::Ok();
  }

  std::string_view text_;
  const std::string& name_;
  const ObjReadOptions& options_;
  int64_t line_ = 0;
  int64_t num_vertices_ = 0, num_triangles_ = 0;  // from the first pass
  int64_t seen_vertices_ = 0;                     // `v` statements parsed so far
  std::vector<uint32_t> corners_;                 // of the current face
};

// ---------------------------------------------------------------------------------------------------
// Writing.

struct Part {
  const Points3d* positions;
  std::span<const uint32_t> indices;
};

Status CheckParts(const std::vector<Part>& parts) {
  for (size_t p = 0; p < parts.size(); ++p) {
    const Points3d& x = *parts[p].positions;
    const std::string label = parts.size() == 1 ? std::string("mesh") : "part " + std::to_string(p);
    for (Eigen::Index v = 0; v < x.rows(); ++v) {
      if (!x.row(v).allFinite()) return InvalidArgument(label + " vertex " + std::to_string(v) + ": position is NaN or Inf");
    }
    const std::span<const uint32_t> idx = parts[p].indices;
    if (idx.size() % 3 != 0) return InvalidArgument(label + ": " + std::to_string(idx.size()) + " indices is not a multiple of 3");
    for (size_t i = 0; i < idx.size(); ++i) {
      if (idx[i] >= x.rows()) {
        return OutOfRange(label + ": index " + std::to_string(idx[i]) + " (corner " + std::to_string(i) + ") is past the " +
                          std::to_string(x.rows()) + " vertices");
      }
    }
  }
  return Status::Ok();
}

// Formats the parts (already checked) into chunks of about `chunk` bytes, each handed to `sink`.
Status Format(const std::vector<Part>& parts, const ObjWriteOptions& options, size_t chunk,
              const std::function<Status(std::string_view)>& sink) {
  std::string out;
  out.reserve(chunk + 256);
  if (!options.comment.empty()) {
    for (size_t start = 0; start < options.comment.size();) {
      size_t end = options.comment.find('\n', start);
      if (end == std::string::npos) end = options.comment.size();
      out += "# ";
      out.append(options.comment, start, end - start);
      out += '\n';
      start = end + 1;
    }
  }
  auto number = [&](double x) {
    char buf[64];
    const std::to_chars_result r = options.precision == ObjPrecision::kExact
                                       ? std::to_chars(buf, buf + sizeof(buf), x)
                                       : std::to_chars(buf, buf + sizeof(buf), x, std::chars_format::general, 9);
    out.append(buf, r.ptr);
  };
  auto integer = [&](uint64_t i) {
    char buf[24];
    out.append(buf, std::to_chars(buf, buf + sizeof(buf), i).ptr);
  };
  auto flush = [&]() -> Status {
    if (out.size() < chunk) return Status::Ok();
    RIGSOLVE_RETURN_IF_ERROR(sink(out));
    out.clear();
    return Status::Ok();
  };
  for (const Part& part : parts) {
    const Points3d& x = *part.positions;
    for (Eigen::Index v = 0; v < x.rows(); ++v) {
      out += "v ";
      number(x(v, 0));
      out += ' ';
      number(x(v, 1));
      out += ' ';
      number(x(v, 2));
      out += '\n';
      RIGSOLVE_RETURN_IF_ERROR(flush());
    }
  }
  uint64_t base = 1;
  for (const Part& part : parts) {
    for (size_t c = 0; c + 2 < part.indices.size(); c += 3) {
      out += 'f';
      for (size_t k = c; k < c + 3; ++k) {
        out += ' ';
        integer(base + part.indices[k]);
      }
      out += '\n';
      RIGSOLVE_RETURN_IF_ERROR(flush());
    }
    base += static_cast<uint64_t>(part.positions->rows());
  }
  return out.empty() ? Status::Ok() : sink(out);
}

Result<std::vector<Part>> MakeParts(const std::vector<Points3d>& positions, const std::vector<std::vector<uint32_t>>& indices) {
  if (positions.size() != indices.size()) {
    return InvalidArgument(std::to_string(positions.size()) + " position arrays but " + std::to_string(indices.size()) +
                           " index lists");
  }
  std::vector<Part> parts;
  for (size_t p = 0; p < positions.size(); ++p) parts.push_back({&positions[p], indices[p]});
  return parts;
}

Status WriteParts(const std::string& path, const std::vector<Part>& parts, const ObjWriteOptions& options) {
  Status checked = CheckParts(parts);
  if (!checked.ok()) return checked.WithContext(path);
  Result<io_internal::AtomicFile> file = io_internal::AtomicFile::Create(path);
  if (!file.ok()) return file.status();
  RIGSOLVE_RETURN_IF_ERROR(Format(parts, options, size_t{1} << 20, [&](std::string_view bytes) { return file->Append(bytes); }));
  return file->Commit();
}

}  // namespace

Result<ObjMesh> ReadObjFromString(std::string_view text, const std::string& name, const ObjReadOptions& options) {
  try {
    return ObjParser(text, name, options).Parse();
  } catch (const std::bad_alloc&) {
    return DataLoss(name + ": out of memory while reading");
  }
}

Result<ObjMesh> ReadObj(const std::string& path, const ObjReadOptions& options) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::file_status st = fs::status(path, ec);
  if (!fs::exists(st)) return IoError(path + ": no such file");
  if (!fs::is_regular_file(st)) return IoError(path + ": not a regular file");
  std::string bytes;
  try {
    std::ifstream in(path, std::ios::binary);
    if (!in) return IoError(path + ": cannot open for reading: " + std::strerror(errno));
    const uintmax_t size = fs::file_size(path, ec);
    if (ec) return IoError(path + ": cannot read its size: " + ec.message());
    bytes.resize(static_cast<size_t>(size));
    in.read(bytes.data(), static_cast<std::streamsize>(size));
    if (static_cast<uintmax_t>(in.gcount()) != size) return IoError(path + ": read failed");
  } catch (const std::bad_alloc&) {
    return IoError(path + ": too large to read into memory");
  }
  return ReadObjFromString(bytes, path, options);
}

Status WriteObj(const std::string& path, const Points3d& positions, std::span<const uint32_t> indices,
                const ObjWriteOptions& options) {
  return WriteParts(path, {{&positions, indices}}, options);
}

Status WriteObj(const std::string& path, const std::vector<Points3d>& positions,
                const std::vector<std::vector<uint32_t>>& indices, const ObjWriteOptions& options) {
  Result<std::vector<Part>> parts = MakeParts(positions, indices);
  if (!parts.ok()) return parts.status().WithContext(path);
  return WriteParts(path, *parts, options);
}

Result<std::string> WriteObjToString(const std::vector<Points3d>& positions,
                                     const std::vector<std::vector<uint32_t>>& indices, const ObjWriteOptions& options) {
  Result<std::vector<Part>> parts = MakeParts(positions, indices);
  if (!parts.ok()) return parts.status();
  RIGSOLVE_RETURN_IF_ERROR(CheckParts(*parts));
  std::string text;
  RIGSOLVE_RETURN_IF_ERROR(Format(*parts, options, size_t{1} << 20, [&](std::string_view bytes) {
    text.append(bytes);
    return Status::Ok();
  }));
  return text;
}

}  // namespace rigsolve
