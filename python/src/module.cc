// The extension module rigsolve._rigsolve; python/rigsolve/__init__.py re-exports it as `rigsolve`.
//
// Bound so far (one file per C++ module): rig/ (bind_rig.cc), skin/ (bind_skin.cc), io/ (bind_io.cc:
// glTF, OBJ, mesh sequences), ik/ (bind_ik.cc), fitting/ pose fitting (bind_pose_fit.cc), weight and
// transform fitting (bind_weight_fit.cc), decomposition (bind_decompose.cc).
//
// Extension points: each solver binds in its own file, registered here, in the same change that adds
// the solver (issue 7). Options become keyword arguments whose defaults are read from the C++ option
// struct (an OptionTable, options.h, registered with AddDefaultOptions for rigsolve.default_options;
// or explicit py::arg defaults as rotation_centers() does); reports become read-only classes;
// long solves release the GIL and take progress callbacks through PythonCallback (callbacks.h), which
// also stops a solve on Ctrl-C. Add the functions to rigsolve/__init__.pyi and tests to
// tests/python/test_<module>.py.
#include <pybind11/pybind11.h>

#include <thread>

#include "callbacks.h"
#include "common.h"

namespace rigsolve::python {

void BindWeightFit(py::module_& m);  // bind_weight_fit.cc
void BindDecompose(py::module_& m);  // bind_decompose.cc

void BindInternal(py::module_& m) {
  // A test hook for callbacks.h: calls callback(i) for i < n from C++ with the GIL released, stopping
  // when it returns False, raises, or Ctrl-C arrives; returns the number of calls that continued.
  m.def(
      "_callback_loop",
      [](int n, py::object callback, double sleep_seconds) {
        PythonCallback cb(std::move(callback));
        int done = 0;
        {
          py::gil_scoped_release release;
          for (int i = 0; i < n; ++i) {
            if (sleep_seconds > 0) std::this_thread::sleep_for(std::chrono::duration<double>(sleep_seconds));
            if (!cb(i)) break;
            ++done;
          }
        }
        cb.RethrowIfFailed();
        return done;
      },
      py::arg("n"), py::arg("callback"), py::arg("sleep_seconds") = 0.0);

  std::string names;
  for (const std::string& n : DefaultOptionNames()) names += (names.empty() ? "'" : ", '") + n + "'";
  const std::string doc = "The keyword options of a solver and their defaults, read from its default-constructed C++\n"
                          "option struct, as a dict. name: one of " + names + ".";
  m.def("default_options", &DefaultOptions, py::arg("name"), doc.c_str());
}

}  // namespace rigsolve::python

PYBIND11_MODULE(_rigsolve, m) {
  namespace rp = rigsolve::python;
  m.doc() = R"doc(
rigsolve: skinning, forward kinematics, inverse kinematics, pose and weight fitting, skinning decomposition,
glTF and OBJ I/O for numpy.

Conventions: metres, radians, seconds; right-handed, +Y up (glTF). Quaternions are (..., 4) arrays in
x, y, z, w order (glTF's and Eigen's). Vertices are (V, 3), faces (F, 3), transforms (J, 4, 4),
weights (V, k) index + (V, k) weight pairs (dense_weights() gives (V, J)). Failed C++ calls raise
ValueError (bad input) or RuntimeError (everything else) with the C++ message.
)doc";
  rp::BindRig(m);
  rp::BindSkin(m);
  rp::BindIo(m);
  rp::BindIk(m);
  rp::BindPoseFit(m);
  rp::BindWeightFit(m);
  rp::BindDecompose(m);
  rp::BindInternal(m);  // last: default_options lists what the solvers registered
}
