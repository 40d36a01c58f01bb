// Internal to io/: a file written beside its destination and renamed into place, so that readers see the
// old file or the whole new one and a failure leaves neither a partial file nor the temporary behind.
//
//   Result<AtomicFile> file = AtomicFile::Create("out/frame.obj");   // out/.frame.obj.tmp-PID-N
//   if (!file.ok()) return file.status();
//   RIGSOLVE_RETURN_IF_ERROR(file->Append("v 0 0 0\n"));
//   return file->Commit();                                            // fsync, close, rename
//
// A file that is destroyed without a successful Commit() is removed. Messages name `path`, never the
// temporary, and every OS failure is kIoError.
#pragma once

#include <span>
#include <string>
#include <string_view>

#include "rigsolve/rig/status.h"

namespace rigsolve::io_internal {

class AtomicFile {
 public:
  // Fails with kInvalidArgument when `path` names no file, kIoError when its folder refuses a new file.
  static Result<AtomicFile> Create(const std::string& path);

  AtomicFile(AtomicFile&& other) noexcept;
  AtomicFile& operator=(AtomicFile&&) = delete;
  AtomicFile(const AtomicFile&) = delete;
  ~AtomicFile();

  Status Append(std::string_view bytes);
  // Flushes to disk and renames the temporary over `path`. After a failure the temporary is gone.
  Status Commit();

 private:
  AtomicFile(std::string path, std::string temp, int fd) : path_(std::move(path)), temp_(std::move(temp)), fd_(fd) {}
  Status Fail(const char* what);  // closes and removes the temporary; the message names path_

  std::string path_;
  std::string temp_;
  int fd_ = -1;
};

// The whole of `bytes` through an AtomicFile.
Status WriteFileAtomically(const std::string& path, std::string_view bytes);

}  // namespace rigsolve::io_internal
