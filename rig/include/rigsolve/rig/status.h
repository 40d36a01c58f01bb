// rigsolve::Status and rigsolve::Result<T>: how every loader, validator and solver reports failure.
//
//   Result<Skeleton> skeleton = Skeleton::Build(raw);
//   if (!skeleton.ok()) { std::cerr << skeleton.status().ToString() << "\n"; return 1; }
//   const Skeleton& s = skeleton.value();
//
// The C++ core never throws: a failed operation returns a Status with a code and a message that names
// the offending item ("joint 'hand_l': parent index 7 is not before the joint"). The Python layer turns
// a failed Status into an exception with the same message.
#pragma once

#include <cassert>
#include <optional>
#include <string>
#include <utility>

namespace rigsolve {

enum class StatusCode {
  kOk = 0,
  kInvalidArgument,   // the caller's input breaks a documented contract (NaN, bad index, bad shape)
  kNotFound,          // a named item (file, joint, animation) does not exist
  kDataLoss,          // a file is truncated or corrupt
  kOutOfRange,        // an index or size past its container
  kFailedPrecondition,
  kUnimplemented,     // valid input that uses a feature rigsolve does not support
  kIoError,           // the operating system refused a read or write
  kInternal,
};

// The lower-case name of a code, e.g. "invalid_argument".
const char* StatusCodeName(StatusCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;  // ok
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

  static Status Ok() { return Status(); }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }
  // "invalid_argument: <message>", or "ok".
  std::string ToString() const;

  // Prefixes the message with context ("RiggedFigure.glb: ..."), keeping the code.
  Status WithContext(const std::string& context) const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

inline Status InvalidArgument(std::string m) { return {StatusCode::kInvalidArgument, std::move(m)}; }
inline Status NotFound(std::string m) { return {StatusCode::kNotFound, std::move(m)}; }
inline Status DataLoss(std::string m) { return {StatusCode::kDataLoss, std::move(m)}; }
inline Status OutOfRange(std::string m) { return {StatusCode::kOutOfRange, std::move(m)}; }
inline Status Unimplemented(std::string m) { return {StatusCode::kUnimplemented, std::move(m)}; }
inline Status IoError(std::string m) { return {StatusCode::kIoError, std::move(m)}; }

// A value or the Status that explains why there is none.
template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : value_(std::move(value)) {}  // NOLINT: implicit by design
  Result(Status status) : status_(std::move(status)) {  // NOLINT
    assert(!status_.ok() && "a Result built from a Status must carry an error");
    if (status_.ok()) status_ = Status(StatusCode::kInternal, "Result built from an ok Status");
  }

  bool ok() const { return value_.has_value(); }
  const Status& status() const { return status_; }
  const T& value() const& { assert(ok()); return *value_; }
  T& value() & { assert(ok()); return *value_; }
  T&& value() && { assert(ok()); return std::move(*value_); }
  const T& operator*() const& { return value(); }
  T& operator*() & { return value(); }
  const T* operator->() const { return &value(); }
  T* operator->() { return &value(); }

 private:
  Status status_;
  std::optional<T> value_;
};

}  // namespace rigsolve

// Returns early from a function returning Status or Result<T> when `expr` is not ok.
#define RIGSOLVE_RETURN_IF_ERROR(expr)              \
  do {                                              \
    ::rigsolve::Status rigsolve_status_ = (expr);   \
    if (!rigsolve_status_.ok()) return rigsolve_status_; \
  } while (0)
