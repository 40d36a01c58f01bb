// Calling Python from C++ code that runs with the GIL released: the pieces every solver binding (IK,
// pose fitting, weight fitting, decomposition) needs for progress callbacks and Ctrl-C.
//
//   PythonCallback progress(callback);            // GIL held; callback may be None
//   Status status;
//   {
//     py::gil_scoped_release release;
//     options.on_iteration = [&](const IterationSummary& it) {
//       return progress(it.iteration, it.cost);     // reacquires the GIL; false: stop the solve
//     };
//     status = Solve(options, &summary);
//   }
//   progress.RethrowIfFailed();                   // the callback's exception, or KeyboardInterrupt
//   ThrowIfError(status);
//
// A callback stops the solve by returning False (exactly False: None and other values continue), by
// raising (the exception is re-raised after the solve returns), or when Ctrl-C arrives (checked before
// each call: KeyboardInterrupt is re-raised the same way). Without a Python callable, pass None: the
// object still checks for Ctrl-C on every call, so a long solve can always be interrupted.
#pragma once

#include <pybind11/pybind11.h>

#include <atomic>
#include <exception>
#include <utility>

namespace rigsolve::python {

namespace py = pybind11;

class PythonCallback {
 public:
  // With the GIL held.
  explicit PythonCallback(py::object fn) : fn_(std::move(fn)) {}
  PythonCallback(const PythonCallback&) = delete;
  PythonCallback& operator=(const PythonCallback&) = delete;
  ~PythonCallback() {
    py::gil_scoped_acquire gil;
    fn_ = py::object();
    error_ = nullptr;
  }

  // From any thread, with or without the GIL: whether the C++ loop should go on.
  template <typename... Args>
  bool operator()(Args&&... args) {
    if (failed_) return false;
    py::gil_scoped_acquire gil;
    if (PyErr_CheckSignals() != 0) return Fail();
    if (fn_.is_none()) return true;
    try {
      py::object r = fn_(std::forward<Args>(args)...);
      return !r.is(py::bool_(false));
    } catch (py::error_already_set&) {
      error_ = std::current_exception();
      failed_ = true;
      return false;
    }
  }

  bool failed() const { return failed_; }

  // With the GIL held, after the C++ loop returned: re-raises what stopped it, if anything.
  void RethrowIfFailed() {
    if (!failed_) return;
    std::exception_ptr e = std::move(error_);
    error_ = nullptr;
    failed_ = false;
    std::rethrow_exception(e);
  }

 private:
  bool Fail() {  // a pending Python error (KeyboardInterrupt from the signal handler)
    try {
      throw py::error_already_set();
    } catch (py::error_already_set&) {
      error_ = std::current_exception();
    }
    failed_ = true;
    return false;
  }

  py::object fn_;
  std::exception_ptr error_;
  std::atomic<bool> failed_{false};  // read without the GIL
};

}  // namespace rigsolve::python
