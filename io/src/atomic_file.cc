#include "atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <filesystem>

namespace rigsolve::io_internal {

Result<AtomicFile> AtomicFile::Create(const std::string& path) {
  namespace fs = std::filesystem;
  const fs::path target(path);
  if (path.empty() || !target.has_filename()) return InvalidArgument("'" + path + "' does not name a file");
  const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
  static std::atomic<unsigned> counter{0};
  std::string temp;
  int fd = -1;
  for (int attempt = 0; attempt < 100 && fd < 0; ++attempt) {
    // Hidden and without the output's extension, so nothing picks up a leftover as an asset or a frame.
    std::string name(1, '.');
    name += target.filename().string();
    name += ".tmp-" + std::to_string(getpid()) + "-" + std::to_string(counter.fetch_add(1));
    temp = (dir / name).string();
    fd = open(temp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd < 0 && errno != EEXIST) break;
  }
  if (fd < 0) return IoError("cannot create a file in '" + dir.string() + "' for '" + path + "': " + std::strerror(errno));
  return AtomicFile(path, std::move(temp), fd);
}

AtomicFile::AtomicFile(AtomicFile&& other) noexcept
    : path_(std::move(other.path_)), temp_(std::move(other.temp_)), fd_(other.fd_) {
  other.fd_ = -1;
  other.temp_.clear();
}

AtomicFile::~AtomicFile() {
  if (fd_ >= 0) close(fd_);
  if (!temp_.empty()) unlink(temp_.c_str());
}

Status AtomicFile::Fail(const char* what) {
  const std::string message = "cannot " + std::string(what) + " '" + path_ + "': " + std::strerror(errno);
  if (fd_ >= 0) close(fd_);
  fd_ = -1;
  if (!temp_.empty()) unlink(temp_.c_str());
  temp_.clear();
  return IoError(message);
}

Status AtomicFile::Append(std::string_view bytes) {
  if (fd_ < 0) return Status(StatusCode::kFailedPrecondition, "'" + path_ + "' is already closed");
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = write(fd_, bytes.data() + done, bytes.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      return Fail("write");
    }
    done += static_cast<size_t>(n);
  }
  return Status::Ok();
}

Status AtomicFile::Commit() {
  if (fd_ < 0) return Status(StatusCode::kFailedPrecondition, "'" + path_ + "' is already closed");
  if (fsync(fd_) != 0) return Fail("flush");
  const int closed = close(fd_);
  fd_ = -1;
  if (closed != 0) return Fail("close");
  if (rename(temp_.c_str(), path_.c_str()) != 0) return Fail("replace");
  temp_.clear();
  return Status::Ok();
}

Status WriteFileAtomically(const std::string& path, std::string_view bytes) {
  Result<AtomicFile> file = AtomicFile::Create(path);
  if (!file.ok()) return file.status();
  RIGSOLVE_RETURN_IF_ERROR(file->Append(bytes));
  return file->Commit();
}

}  // namespace rigsolve::io_internal
