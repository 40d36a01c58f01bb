// Helpers shared by the binding files: Status to Python exceptions, numpy checks and conversions, and
// the thread pool the skinning kernels run on.
//
//   ThrowIfError(status);                                   // ValueError / RuntimeError with the message
//   py::array_t<double> t = Float64Array(obj, "translations", {j, 3}, "(J, 3)");
//   CheckFinite(t, "translations");                         // ValueError naming the element
//
// Error conventions (every binding follows them):
// - a failed Status: ValueError for kInvalidArgument, kOutOfRange and kNotFound (bad input), RuntimeError
//   for every other code; the message is the C++ message, unchanged;
// - a wrong dtype (a bool, complex, object or string array where numbers are wanted, a float array where
//   integers are wanted, an output array of the wrong dtype): TypeError;
// - a wrong shape, NaN/Inf, an index out of range: ValueError naming the argument ("positions: ...").
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cstdint>
#include <functional>
#include <initializer_list>
#include <string>
#include <vector>

#include "rigsolve/rig/skeleton.h"
#include "rigsolve/rig/status.h"
#include "rigsolve/rig/types.h"

namespace rigsolve {
class ParallelRunner;
}  // namespace rigsolve

namespace rigsolve::python {

namespace py = pybind11;

using CArrayD = py::array_t<double, py::array::c_style>;

// Raises the Python exception for a failed Status (see the top of this file); does nothing when ok.
// Safe to call without the GIL: the exception is a C++ one until pybind11 translates it.
void ThrowIfError(const Status& status);

template <typename T>
T ValueOrThrow(Result<T>&& result) {
  ThrowIfError(result.status());
  return std::move(result).value();
}

// The Python type name of an object, for messages ("got float").
std::string TypeNameOf(py::handle obj);

// The argument as a numpy array (np.asarray for lists and other array-likes). TypeError for None.
py::array AsArray(py::handle obj, const std::string& name);

// Raises TypeError unless `a` holds real numbers (a float, signed or unsigned integer dtype).
void RequireReal(const py::array& a, const std::string& name);
// Raises TypeError unless `a` holds integers (signed or unsigned).
void RequireInteger(const py::array& a, const std::string& name);

// "(5, 3)".
std::string ShapeString(const py::array& a);
// Raises ValueError unless a.shape matches `dims` (-1: any size). `text` names the dims, e.g. "(J, 3)".
void CheckShape(const py::array& a, const std::string& name, std::initializer_list<py::ssize_t> dims, const char* text);

// A C-contiguous float64 array of the given shape, converted (copied) only when `obj` is not one already.
py::array_t<double, py::array::c_style> Float64Array(py::handle obj, const std::string& name,
                                                     std::initializer_list<py::ssize_t> dims, const char* text);
// The same for int64 (integer dtypes only).
py::array_t<int64_t, py::array::c_style> Int64Array(py::handle obj, const std::string& name,
                                                    std::initializer_list<py::ssize_t> dims, const char* text);

// Raises ValueError naming the first element that is NaN or Inf ("translations[2, 1] is nan").
void CheckFinite(const py::array_t<double, py::array::c_style>& a, const std::string& name);

// Small fixed-size values (IK targets, job vectors): a (3,) or (4,) array-like, finite, else ValueError
// naming `name`. UnitQuaternion takes x, y, z, w, requires a norm within 1e-3 of 1 and normalises.
Eigen::Vector3d Vector3(py::handle obj, const std::string& name);
Eigen::Quaterniond UnitQuaternion(py::handle obj, const std::string& name);
// (3,) and (4,) (x, y, z, w) float64 arrays.
py::array_t<double> Vector3ToArray(const Eigen::Vector3d& v);
py::array_t<double> QuaternionToArray(const Eigen::Quaterniond& q);

// A joint given by index or by name: its index in `skeleton` (ValueError when out of range or unknown).
int JointIndex(const Skeleton& skeleton, py::handle joint, const std::string& name);

// A read-only view flag for arrays that are snapshots of immutable C++ state (Skeleton properties).
py::array ReadOnly(py::array a);

// A new C-contiguous array of `shape` that owns `values` (moved in, no copy): the capsule frees it.
template <typename Scalar, typename Container>
py::array_t<Scalar> AdoptArray(Container&& values, std::vector<py::ssize_t> shape) {
  py::ssize_t n = 1;
  for (py::ssize_t d : shape) n *= d;
  if (n == 0) return py::array_t<Scalar>(shape);
  auto* heap = new Container(std::move(values));
  py::capsule owner(heap, [](void* p) { delete static_cast<Container*>(p); });
  return py::array_t<Scalar>(shape, reinterpret_cast<const Scalar*>(heap->data()), owner);
}

// (J, 4, 4) float64 from J affine maps (bottom row 0 0 0 1).
py::array_t<double> AffinesToArray(const std::vector<Affine3<double>>& m);
// J affine maps from (J, 4, 4) or (J, 3, 4) numbers (any real dtype); a 4x4 whose bottom row is not
// 0 0 0 1 (within 1e-9) or a non-finite entry is a ValueError. `j` = -1 takes any count.
std::vector<Affine3<double>> ArrayToAffines(py::handle obj, const std::string& name, py::ssize_t j);

// The process-wide pool the skinning kernels run on (created on first use with
// std::thread::hardware_concurrency() threads, never destroyed: worker threads must not be joined
// while the interpreter shuts down; a forked child gets a new one). Its ParallelFor serialises
// concurrent callers.
ParallelRunner* Pool();
// Threads to use for `work` items when the caller asked for `requested` (0: automatic).
int ResolveThreads(int requested, size_t work);

// (V, num_joints) float64 dense weights from (V, k) influences (bind_skin.cc; also MeshPrimitive's method).
py::array DenseWeights(py::handle joint_indices, py::handle joint_weights, int num_joints);

// rigsolve.default_options(name): each solver binding registers the keyword defaults of its option
// struct under a name ("ik_solver", "pose_fit", ...; module.cc binds the function).
void AddDefaultOptions(const std::string& name, std::function<py::dict()> defaults);
py::dict DefaultOptions(const std::string& name);
std::vector<std::string> DefaultOptionNames();

// Registration, one per binding file (module.cc calls them in this order).
void BindRig(py::module_& m);
void BindSkin(py::module_& m);
void BindIo(py::module_& m);
void BindIk(py::module_& m);
void BindPoseFit(py::module_& m);
void BindInternal(py::module_& m);

}  // namespace rigsolve::python
