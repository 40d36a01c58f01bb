// Conversions the fitting bindings share (bind_weight_fit.cc, bind_decompose.cc): rest meshes and frame
// stacks in, per-element reports and per-frame stacks of affine maps out, and the "0 = every core" thread option.
#pragma once

#include <algorithm>
#include <thread>
#include <vector>

#include "common.h"
#include "types.h"

namespace rigsolve::python {

// "num_threads": an int >= 1, or 0 for every core (as PoseFitter's "threads").
inline int ParseThreadCount(py::handle v) {
  if (py::isinstance<py::bool_>(v) || !PyIndex_Check(v.ptr())) {
    throw py::type_error("num_threads: expected int, got " + TypeNameOf(v));
  }
  const int n = py::reinterpret_steal<py::int_>(PyNumber_Index(v.ptr())).cast<int>();
  return n == 0 ? static_cast<int>(std::max(1u, std::thread::hardware_concurrency())) : n;
}

// (V, 3) float64, copied.
inline Points3d RestPoints(const py::object& rest) {
  CArrayD r = Float64Array(rest, "rest", {-1, 3}, "(V, 3)");
  return Eigen::Map<const Points3d>(r.data(), r.shape(0), 3);
}

// (F, V, 3), or a list of F (V, 3) arrays (through np.asarray), copied into F meshes.
inline std::vector<Points3d> FramePoints(const py::object& frames, py::ssize_t v) {
  CArrayD all = Float64Array(frames, "frames", {-1, v, 3}, "(F, V, 3)");
  std::vector<Points3d> out;
  out.reserve(all.shape(0));
  for (py::ssize_t f = 0; f < all.shape(0); ++f) out.emplace_back(Eigen::Map<const Points3d>(all.data() + f * v * 3, v, 3));
  return out;
}

// (F, J, 4, 4) float64.
inline py::array_t<double> FrameAffinesToArray(const std::vector<std::vector<Affine3<double>>>& m, py::ssize_t j) {
  const py::ssize_t f = static_cast<py::ssize_t>(m.size());
  py::array_t<double> out({f, j, py::ssize_t{4}, py::ssize_t{4}});
  double* p = out.mutable_data();
  for (const auto& frame : m) {
    for (const Affine3<double>& a : frame) {
      for (int r = 0; r < 4; ++r) {
        for (int c = 0; c < 4; ++c) *p++ = r < 3 ? a.matrix()(r, c) : (c == 3 ? 1.0 : 0.0);
      }
    }
  }
  return out;
}

// A 1-D float64 array of any numeric vector.
template <typename T>
py::array_t<double> DoubleArray(const std::vector<T>& v) {
  py::array_t<double> a({static_cast<py::ssize_t>(v.size())});
  std::copy(v.begin(), v.end(), a.mutable_data());
  return a;
}

}  // namespace rigsolve::python
