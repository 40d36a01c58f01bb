// skin/: LBS, DQS, centres of rotation and LBS/DQS blend over whole meshes (the batch kernels of
// skinning_job.h over the caller's numpy memory, or the reference templates of skin_mesh.h), rotation
// centres, and dense <-> sparse weights.
//
// Zero-copy rules (what the batch path reads in place; anything else is converted once per call):
//   positions, normals, centers: float32 or float64 (V, 3), any positive strides, aligned;
//   joint_indices: uint16 (V, k) whose rows are contiguous (strides[1] == 2);
//   joint_weights: float32 (V, k) whose rows are contiguous (strides[1] == 4);
//   blend: float32 (V,) with positive stride.
// Outputs are new C-contiguous arrays, or the caller's `out` / `out_normals` (written in place; `out`
// may be `positions` itself, `out_normals` may be `normals`).
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <optional>

#include "common.h"
#include "rigsolve/skin/cor.h"
#include "rigsolve/skin/skin_mesh.h"
#include "rigsolve/skin/skinning_job.h"

namespace rigsolve::python {
namespace {

template <typename T>
bool IsDtype(const py::array& a) {
  return a.dtype().is(py::dtype::of<T>());
}

bool Aligned(const void* p, size_t alignment) { return reinterpret_cast<uintptr_t>(p) % alignment == 0; }

// A (V, 3) stream over an array's memory; `keep` holds whatever array the stream reads.
template <typename T>
struct Vec3Array {
  py::array keep;
  Vec3Stream<T> stream;
};

// Whether the kernels can address `a` (already checked to be (V, 3)) in place as a stream of T.
template <typename T>
bool Streamable(const py::array& a) {
  if (!IsDtype<T>(a)) return false;
  const py::ssize_t s0 = a.strides(0), s1 = a.strides(1);
  return s0 > 0 && s1 > 0 && s0 % static_cast<py::ssize_t>(sizeof(T)) == 0 &&
         s1 % static_cast<py::ssize_t>(sizeof(T)) == 0 && Aligned(a.data(), alignof(T));
}

template <typename T>
Vec3Array<const T> InputVec3(const py::object& obj, const std::string& name, py::ssize_t v) {
  py::array a = AsArray(obj, name);
  RequireReal(a, name);
  CheckShape(a, name, {v, 3}, "(V, 3)");
  if (!Streamable<T>(a)) a = py::array_t<T, py::array::c_style | py::array::forcecast>::ensure(a);
  Vec3Array<const T> r;
  r.keep = a;
  r.stream = {static_cast<const T*>(a.data()), static_cast<size_t>(v), static_cast<size_t>(a.strides(0)),
              static_cast<size_t>(a.strides(1))};
  return r;
}

template <typename T>
Vec3Array<T> OutputVec3(const py::object& obj, const std::string& name, py::ssize_t v) {
  Vec3Array<T> r;
  if (obj.is_none()) {
    py::array_t<T> a({v, py::ssize_t{3}});
    r.keep = a;
    r.stream = Vec3Stream<T>::Packed(a.mutable_data(), static_cast<size_t>(v));
    return r;
  }
  if (!py::isinstance<py::array>(obj)) throw py::type_error(name + ": expected a numpy array or None");
  py::array a = py::reinterpret_borrow<py::array>(obj);
  if (!IsDtype<T>(a)) {
    throw py::type_error(name + ": expected dtype " + py::str(py::dtype::of<T>()).cast<std::string>() +
                         " (the dtype of the result), got " + py::str(a.dtype()).cast<std::string>());
  }
  CheckShape(a, name, {v, 3}, "(V, 3)");
  if (!a.writeable()) throw py::value_error(name + ": the array is read-only");
  const py::ssize_t s0 = a.strides(0), s1 = a.strides(1);
  const bool separate = s0 >= 3 * s1 || s1 >= v * s0;  // vertices do not overlap each other
  if (v > 0 && (!Streamable<T>(a) || !separate)) {
    throw py::value_error(name + ": strides (" + std::to_string(s0) + ", " + std::to_string(s1) +
                          ") cannot be written in place (need positive, non-overlapping, aligned strides)");
  }
  r.keep = a;
  r.stream = {static_cast<T*>(a.mutable_data()), static_cast<size_t>(v), static_cast<size_t>(s0),
              static_cast<size_t>(s1)};
  return r;
}

// Byte extent of a stream, for overlap checks.
template <typename S>
std::pair<uintptr_t, uintptr_t> Extent(const S& s, size_t v, size_t value_size) {
  const uintptr_t lo = reinterpret_cast<uintptr_t>(s.data);
  return {lo, lo + (v - 1) * s.stride + 2 * s.component_stride + value_size};
}

template <typename A, typename B>
void CheckNoOverlap(const A& out, const B& in, size_t v, size_t value_size, const char* out_name, const char* in_name,
                    bool identical_allowed) {
  if (v == 0 || out.data == nullptr || in.data == nullptr) return;
  if (identical_allowed && static_cast<const void*>(out.data) == static_cast<const void*>(in.data) &&
      out.stride == in.stride && out.component_stride == in.component_stride) {
    return;  // in place: each vertex is read before it is written
  }
  const auto [a0, a1] = Extent(out, v, value_size);
  const auto [b0, b1] = Extent(in, v, value_size);
  if (a0 < b1 && b0 < a1) {
    throw py::value_error(std::string(out_name) + " overlaps " + in_name +
                          (identical_allowed ? " (only the very same array may be used in place)" : ""));
  }
}

// V x k joint indices (uint16) and weights (float32), in place when their rows are contiguous.
struct Influences {
  py::array keep_indices, keep_weights;
  const uint16_t* indices = nullptr;
  size_t index_stride = 0;  // bytes between vertices
  const float* weights = nullptr;
  size_t weight_stride = 0;
  int k = 0;
  size_t v = 0;
  uint16_t index(size_t vertex, int i) const {
    return reinterpret_cast<const uint16_t*>(reinterpret_cast<const char*>(indices) + vertex * index_stride)[i];
  }
  float weight(size_t vertex, int i) const {
    return reinterpret_cast<const float*>(reinterpret_cast<const char*>(weights) + vertex * weight_stride)[i];
  }
};

bool RowsContiguous(const py::array& a, size_t value_size, py::ssize_t k) {
  const py::ssize_t vs = static_cast<py::ssize_t>(value_size);
  return a.strides(1) == vs &&
         (a.shape(0) <= 1 || (a.strides(0) > 0 && a.strides(0) % vs == 0 && a.strides(0) >= vs * k)) &&
         Aligned(a.data(), value_size);
}

Influences GetInfluences(const py::object& joint_indices, const py::object& joint_weights, py::ssize_t v) {
  Influences r;
  py::array ji = AsArray(joint_indices, "joint_indices");
  RequireInteger(ji, "joint_indices");
  if (ji.ndim() != 2 || ji.shape(0) != v) {
    throw py::value_error("joint_indices: expected shape (V, k) with V = " + std::to_string(v) + ", got " +
                          ShapeString(ji));
  }
  const py::ssize_t k = ji.shape(1);
  if (k < 1 || k > 64)
    throw py::value_error("joint_indices: k = " + std::to_string(k) + " influences; expected 1 to 64");
  if (!(IsDtype<uint16_t>(ji) && RowsContiguous(ji, 2, k))) {
    py::array_t<int64_t, py::array::c_style> wide =
        py::array_t<int64_t, py::array::c_style | py::array::forcecast>::ensure(ji);
    py::array_t<uint16_t> narrow({v, k});
    for (py::ssize_t i = 0; i < wide.size(); ++i) {
      const int64_t x = wide.data()[i];
      if (x < 0 || x > 65535) {
        throw py::value_error("joint_indices[" + std::to_string(i / k) + ", " + std::to_string(i % k) +
                              "] = " + std::to_string(x) + " is outside [0, 65535]");
      }
      narrow.mutable_data()[i] = static_cast<uint16_t>(x);
    }
    ji = narrow;
  }
  py::array jw = AsArray(joint_weights, "joint_weights");
  RequireReal(jw, "joint_weights");
  CheckShape(jw, "joint_weights", {v, k}, "(V, k) like joint_indices");
  if (!(IsDtype<float>(jw) && RowsContiguous(jw, 4, k))) {
    jw = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(jw);
  }
  r.keep_indices = ji;
  r.keep_weights = jw;
  r.indices = static_cast<const uint16_t*>(ji.data());
  r.index_stride = v > 1 ? static_cast<size_t>(ji.strides(0)) : 2 * k;
  r.weights = static_cast<const float*>(jw.data());
  r.weight_stride = v > 1 ? static_cast<size_t>(jw.strides(0)) : 4 * k;
  r.k = static_cast<int>(k);
  r.v = static_cast<size_t>(v);
  return r;
}

// Weights finite and non-negative; an index with non-zero weight below num_joints. Runs without the GIL.
Status ValidateInfluences(const Influences& in, size_t num_joints) {
  for (size_t v = 0; v < in.v; ++v) {
    for (int i = 0; i < in.k; ++i) {
      const float w = in.weight(v, i);
      auto at = [&] { return "[" + std::to_string(v) + ", " + std::to_string(i) + "]"; };
      if (!(w >= 0) || !std::isfinite(w)) {
        return InvalidArgument("joint_weights" + at() + " = " + std::to_string(w) +
                               ": weights must be finite and >= 0");
      }
      if (w != 0 && in.index(v, i) >= num_joints) {
        return OutOfRange("joint_indices" + at() + " = " + std::to_string(in.index(v, i)) + " (weight " +
                          std::to_string(w) + ") is past the " + std::to_string(num_joints) + " skinning matrices");
      }
    }
  }
  return Status::Ok();
}

template <typename T>
Status ValidateFinite(const Vec3Stream<const T>& s, size_t v, const char* name) {
  if (s.data == nullptr) return Status::Ok();
  const char* base = reinterpret_cast<const char*>(s.data);
  for (size_t i = 0; i < v; ++i) {
    for (size_t c = 0; c < 3; ++c) {
      const T x = *reinterpret_cast<const T*>(base + i * s.stride + c * s.component_stride);
      if (!std::isfinite(x)) {
        return InvalidArgument(std::string(name) + "[" + std::to_string(i) + ", " + std::to_string(c) + "] is " +
                               (std::isnan(x) ? "nan" : "inf") + " (not finite)");
      }
    }
  }
  return Status::Ok();
}

// Blend factors: a number for every vertex, or (V,) values, each in [0, 1].
struct BlendFactors {
  py::array keep;
  std::vector<float> filled;
  StridedSpan<const float> span;
};

BlendFactors GetBlend(const py::object& blend, py::ssize_t v) {
  BlendFactors b;
  py::array a = AsArray(blend, "blend");
  RequireReal(a, "blend");
  if (a.ndim() == 0) {
    const double x = py::array_t<double, py::array::forcecast>::ensure(a).data()[0];
    if (!(x >= 0 && x <= 1)) throw py::value_error("blend: " + std::to_string(x) + " is outside [0, 1]");
    b.filled.assign(static_cast<size_t>(v), static_cast<float>(x));
    b.span = {b.filled.data(), b.filled.size(), sizeof(float)};
    return b;
  }
  CheckShape(a, "blend", {v}, "(V,)");
  if (!(IsDtype<float>(a) && (v <= 1 || (a.strides(0) > 0 && a.strides(0) % 4 == 0)) && Aligned(a.data(), 4))) {
    a = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(a);
  }
  b.keep = a;
  b.span = {static_cast<const float*>(a.data()), static_cast<size_t>(v),
            v > 1 ? static_cast<size_t>(a.strides(0)) : sizeof(float)};
  return b;
}

Status ValidateBlend(const BlendFactors& b) {
  for (size_t i = 0; i < b.span.size; ++i) {
    const float x = *reinterpret_cast<const float*>(reinterpret_cast<const char*>(b.span.data) + i * b.span.stride);
    if (!(x >= 0 && x <= 1)) {
      return InvalidArgument("blend[" + std::to_string(i) + "] = " + std::to_string(x) + " is outside [0, 1]");
    }
  }
  return Status::Ok();
}

// The double-precision reference loop (skin_mesh.h) over the same streams: for reference=True and for
// k > kMaxJobInfluences (the batch kernels stop at 8 influences).
template <typename T>
Status RunReference(SkinningMethod method, const std::vector<Affine3<double>>& skinning, const Vec3Stream<const T>& pos,
                    const Vec3Stream<const T>& nrm, const Influences& inf, const Vec3Stream<const T>& ctr,
                    const StridedSpan<const float>& blend, const Vec3Stream<T>& out, const Vec3Stream<T>& out_n,
                    size_t v) {
  auto read = [v](const Vec3Stream<const T>& s) {
    Points3d p(static_cast<Eigen::Index>(v), 3);
    const char* base = reinterpret_cast<const char*>(s.data);
    for (size_t i = 0; i < v; ++i) {
      for (size_t c = 0; c < 3; ++c)
        p(i, c) = *reinterpret_cast<const T*>(base + i * s.stride + c * s.component_stride);
    }
    return p;
  };
  auto write = [v](const Points3d& p, const Vec3Stream<T>& s) {
    char* base = reinterpret_cast<char*>(s.data);
    for (size_t i = 0; i < v; ++i) {
      for (size_t c = 0; c < 3; ++c)
        *reinterpret_cast<T*>(base + i * s.stride + c * s.component_stride) = static_cast<T>(p(i, c));
    }
  };
  const Points3d rest = read(pos);
  Points3d rest_n, centres;
  if (nrm.data) rest_n = read(nrm);
  if (ctr.data) centres = read(ctr);
  SkinWeights w = SkinWeights::Zeros(static_cast<int>(v), inf.k);
  for (size_t i = 0; i < v; ++i) {
    for (int s = 0; s < inf.k; ++s) {
      w.joint(static_cast<int>(i), s) = inf.index(i, s);
      w.weight(static_cast<int>(i), s) = inf.weight(i, s);
    }
  }
  std::vector<float> factors;
  for (size_t i = 0; blend.data && i < v; ++i) {
    factors.push_back(*reinterpret_cast<const float*>(reinterpret_cast<const char*>(blend.data) + i * blend.stride));
  }
  SkinMeshInput in;
  in.method = method;
  in.skinning = skinning;
  in.rest = &rest;
  in.rest_normals = nrm.data ? &rest_n : nullptr;
  in.weights = &w;
  in.centers = ctr.data ? &centres : nullptr;
  in.blend = factors;
  Points3d p, n;
  RIGSOLVE_RETURN_IF_ERROR(SkinMesh(in, &p, &n));
  write(p, out);
  if (out_n.data) write(n, out_n);
  return Status::Ok();
}

template <typename T>
py::object SkinT(SkinningMethod method, const std::vector<Affine3<double>>& skinning, const py::object& positions,
                 const py::object& normals, const py::object& joint_indices, const py::object& joint_weights,
                 const py::object& centers, const py::object& blend, const py::object& out,
                 const py::object& out_normals, int threads, bool check_finite, bool reference) {
  const py::ssize_t v = AsArray(positions, "positions").shape(0);
  Vec3Array<const T> pos = InputVec3<T>(positions, "positions", v);
  Vec3Array<const T> nrm;
  if (!normals.is_none()) nrm = InputVec3<T>(normals, "normals", v);
  if (normals.is_none() && !out_normals.is_none()) throw py::value_error("out_normals: given without normals");
  const Influences inf = GetInfluences(joint_indices, joint_weights, v);
  Vec3Array<const T> ctr;
  if (method == SkinningMethod::kCor) {
    if (centers.is_none()) throw py::value_error("centers: method 'cor' needs (V, 3) centres (rotation_centers())");
    ctr = InputVec3<T>(centers, "centers", v);
  } else if (!centers.is_none()) {
    throw py::value_error("centers: only method 'cor' uses centres of rotation");
  }
  BlendFactors bf;
  if (method == SkinningMethod::kBlend) bf = GetBlend(blend, v);
  Vec3Array<T> outp = OutputVec3<T>(out, "out", v);
  Vec3Array<T> outn;
  if (!normals.is_none()) outn = OutputVec3<T>(out_normals, "out_normals", v);
  const size_t nv = static_cast<size_t>(v);
  CheckNoOverlap(outp.stream, pos.stream, nv, sizeof(T), "out", "positions", true);
  CheckNoOverlap(outp.stream, nrm.stream, nv, sizeof(T), "out", "normals", false);
  CheckNoOverlap(outp.stream, ctr.stream, nv, sizeof(T), "out", "centers", false);
  CheckNoOverlap(outn.stream, nrm.stream, nv, sizeof(T), "out_normals", "normals", true);
  CheckNoOverlap(outn.stream, pos.stream, nv, sizeof(T), "out_normals", "positions", false);
  CheckNoOverlap(outn.stream, ctr.stream, nv, sizeof(T), "out_normals", "centers", false);
  CheckNoOverlap(outn.stream, outp.stream, nv, sizeof(T), "out_normals", "out", false);
  const int num_threads = ResolveThreads(threads, nv);

  Status status;
  {
    py::gil_scoped_release release;
    status = ValidateInfluences(inf, skinning.size());
    if (status.ok() && check_finite) status = ValidateFinite(pos.stream, nv, "positions");
    if (status.ok() && check_finite) status = ValidateFinite(nrm.stream, nv, "normals");
    if (status.ok() && check_finite) status = ValidateFinite(ctr.stream, nv, "centers");
    if (status.ok() && method == SkinningMethod::kBlend) status = ValidateBlend(bf);
    if (status.ok() && nv > 0) {
      if (reference || inf.k > kMaxJobInfluences) {
        status = RunReference<T>(method, skinning, pos.stream, nrm.stream, inf, ctr.stream, bf.span, outp.stream,
                                 outn.stream, nv);
      } else {
        SkinningPalette<T> palette(static_cast<int>(skinning.size()));
        status = palette.Update(std::span<const Affine3<double>>(skinning),
                                method == SkinningMethod::kLbs ? PaletteContents::kLinear : PaletteContents::kAll);
        if (status.ok()) {
          SkinningJob<T> job;
          job.method = method;
          job.influences = inf.k;
          job.palette = &palette;
          job.begin = 0;
          job.end = nv;
          job.in_positions = pos.stream;
          job.in_normals = nrm.stream;
          job.joint_indices = {inf.indices, nv, inf.index_stride};
          job.joint_weights = {inf.weights, nv, inf.weight_stride};
          job.cor_centres = ctr.stream;
          job.blend_factors = bf.span;
          job.out_positions = outp.stream;
          job.out_normals = outn.stream;
          status = RunParallel(job, num_threads > 1 ? Pool() : nullptr, num_threads);
        }
      }
    }
  }
  ThrowIfError(status);
  if (normals.is_none()) return outp.keep;
  return py::make_tuple(outp.keep, outn.keep);
}

py::object Skin(SkinningMethod method, const py::object& skinning, const py::object& positions,
                const py::object& joint_indices, const py::object& joint_weights, const py::object& normals,
                const py::object& centers, const py::object& blend, const py::object& out,
                const py::object& out_normals, int threads, bool check_finite, bool reference) {
  const std::vector<Affine3<double>> m = ArrayToAffines(skinning, "skinning", -1);
  if (m.empty()) throw py::value_error("skinning: no matrices (expected (J, 4, 4) with J >= 1)");
  if (m.size() > 65535) throw py::value_error("skinning: more than 65535 matrices");
  py::array p = AsArray(positions, "positions");
  RequireReal(p, "positions");
  CheckShape(p, "positions", {-1, 3}, "(V, 3)");
  if (IsDtype<float>(p)) {
    return SkinT<float>(method, m, p, normals, joint_indices, joint_weights, centers, blend, out, out_normals, threads,
                        check_finite, reference);
  }
  return SkinT<double>(method, m, p, normals, joint_indices, joint_weights, centers, blend, out, out_normals, threads,
                       check_finite, reference);
}

SkinningMethod ParseMethod(const std::string& name) { return ValueOrThrow(ParseSkinningMethod(name)); }

}  // namespace

// ---- Weights helpers ---------------------------------------------------------------------------------

py::array DenseWeights(py::handle joint_indices, py::handle joint_weights, int num_joints) {
  if (num_joints < 1) throw py::value_error("num_joints: expected >= 1, got " + std::to_string(num_joints));
  const py::ssize_t v = AsArray(joint_indices, "joint_indices").shape(0);
  const Influences inf = GetInfluences(py::reinterpret_borrow<py::object>(joint_indices),
                                       py::reinterpret_borrow<py::object>(joint_weights), v);
  py::array_t<double> dense({v, static_cast<py::ssize_t>(num_joints)});
  double* d = dense.mutable_data();
  Status status;
  {
    py::gil_scoped_release release;
    status = ValidateInfluences(inf, static_cast<size_t>(num_joints));
    if (status.ok()) {
      std::fill(d, d + v * num_joints, 0.0);
      for (size_t i = 0; i < inf.v; ++i) {
        for (int s = 0; s < inf.k; ++s) {
          const float w = inf.weight(i, s);
          if (w != 0) d[i * num_joints + inf.index(i, s)] += w;  // repeated joints add up
        }
      }
    }
  }
  ThrowIfError(status);
  return dense;
}

namespace {

py::tuple SparseWeights(const py::object& dense, int max_influences, bool normalize) {
  if (max_influences < 1 || max_influences > 64) {
    throw py::value_error("max_influences: expected 1 to 64, got " + std::to_string(max_influences));
  }
  CArrayD d = Float64Array(dense, "dense", {-1, -1}, "(V, J)");
  const py::ssize_t v = d.shape(0), j = d.shape(1);
  if (j < 1 || j > 65535) throw py::value_error("dense: J = " + std::to_string(j) + " joints; expected 1 to 65535");
  const int k = max_influences;
  py::array_t<uint16_t> idx({v, static_cast<py::ssize_t>(k)});
  py::array_t<float> w({v, static_cast<py::ssize_t>(k)});
  uint16_t* ip = idx.mutable_data();
  float* wp = w.mutable_data();
  Status status;
  {
    py::gil_scoped_release release;
    std::vector<int> order(j);
    for (py::ssize_t i = 0; i < v && status.ok(); ++i) {
      const double* row = d.data() + i * j;
      for (py::ssize_t c = 0; c < j; ++c) {
        if (!(row[c] >= 0) || !std::isfinite(row[c])) {
          status = InvalidArgument("dense[" + std::to_string(i) + ", " + std::to_string(c) +
                                   "] = " + std::to_string(row[c]) + ": weights must be finite and >= 0");
          break;
        }
      }
      if (!status.ok()) break;
      std::iota(order.begin(), order.end(), 0);
      const int take = static_cast<int>(std::min<py::ssize_t>(k, j));
      // Largest first; ties keep the lower joint index.
      std::partial_sort(order.begin(), order.begin() + take, order.end(),
                        [row](int a, int b) { return row[a] > row[b] || (row[a] == row[b] && a < b); });
      double sum = 0;
      for (int s = 0; s < take; ++s) sum += row[order[s]];
      for (int s = 0; s < k; ++s) {
        const bool used = s < take && row[order[s]] > 0;
        ip[i * k + s] = used ? static_cast<uint16_t>(order[s]) : 0;
        wp[i * k + s] = used ? static_cast<float>(normalize && sum > 0 ? row[order[s]] / sum : row[order[s]]) : 0.0f;
      }
    }
  }
  ThrowIfError(status);
  return py::make_tuple(idx, w);
}

py::array RotationCenters(const py::object& positions, const py::object& faces, const py::object& joint_indices,
                          const py::object& joint_weights, double sigma, double min_weight, int threads) {
  CArrayD p = Float64Array(positions, "positions", {-1, 3}, "(V, 3)");
  const py::ssize_t v = p.shape(0);
  py::array_t<int64_t, py::array::c_style> f = Int64Array(faces, "faces", {-1, 3}, "(F, 3)");
  const Influences inf = GetInfluences(joint_indices, joint_weights, v);
  RotationCenterOptions options;
  options.sigma = sigma;
  options.min_weight = min_weight;
  options.threads = threads;
  if (threads < 0) throw py::value_error("threads: expected 0 (automatic) or a positive count");
  Points3d rest = Eigen::Map<const Points3d>(p.data(), v, 3);
  std::vector<uint32_t> tris(f.size());
  for (py::ssize_t i = 0; i < f.size(); ++i) {
    const int64_t x = f.data()[i];
    if (x < 0 || x >= v) {
      throw py::value_error("faces[" + std::to_string(i / 3) + ", " + std::to_string(i % 3) +
                            "] = " + std::to_string(x) + " is not a vertex index (V = " + std::to_string(v) + ")");
    }
    tris[i] = static_cast<uint32_t>(x);
  }
  SkinWeights w = SkinWeights::Zeros(static_cast<int>(v), inf.k);
  for (size_t i = 0; i < inf.v; ++i) {
    for (int s = 0; s < inf.k; ++s) {
      w.joint(static_cast<int>(i), s) = inf.index(i, s);
      w.weight(static_cast<int>(i), s) = inf.weight(i, s);
    }
  }
  std::optional<Result<Points3d>> result;
  {
    py::gil_scoped_release release;
    result.emplace(ComputeRotationCenters(rest, tris, w, options));
  }
  Points3d centres = ValueOrThrow(std::move(*result));
  return AdoptArray<double>(std::move(centres), {v, 3});
}

constexpr const char* kSkinArgsDoc = R"doc(
Args:
    skinning: (J, 4, 4) or (J, 3, 4) skinning matrices (skinning_matrices(): model @ inverse bind), any
        real dtype (used in float64 for the rigid / stretch split, then in the positions' precision).
    positions: (V, 3) rest positions, bind-time model space, metres. float64 or float32: the result has
        the same dtype (other real dtypes are converted to float64). Read in place (no copy) for any
        positive, aligned strides.
    joint_indices: (V, k) joint indices (any integer dtype; uint16 with contiguous rows is read in place).
        Slots with weight 0 may hold any index.
    joint_weights: (V, k) weights, finite and >= 0, used as given (normalise them first if they must sum
        to one). float32 with contiguous rows is read in place; other dtypes are converted to float32.
    normals: optional (V, 3) unit rest normals; when given, the result is (positions, normals).
    out, out_normals: optional preallocated (V, 3) results of the positions' dtype, written in place
        (out may be positions itself, out_normals may be normals).
    threads: 0 picks a count from V and the cores; 1 runs on the calling thread; n uses up to n.
    check_finite: scan positions / normals / centres for NaN and Inf first (ValueError).
    reference: use the double-precision per-vertex reference loop (skin_mesh.h) instead of the batch
        kernels (also used automatically for k > 8).

Returns:
    (V, 3) posed positions in model space, or (positions, normals) when normals are given.

Raises:
    ValueError: wrong shapes, NaN/Inf, negative weights, an index with non-zero weight >= J, overlapping
        outputs.
    TypeError: non-numeric arrays, a float array of joint indices, an `out` of the wrong dtype.

The GIL is released while the kernels run.
)doc";

std::string SkinDoc(const char* head) { return std::string(head) + kSkinArgsDoc; }

// base + Σ_t weights[t] displacements[t] over (V, 3) `base` (float32 or float64: the result keeps its
// dtype, accumulated in float64), as morph_targets.h applies glTF morph targets.
py::array ApplyMorph(const py::object& base, const py::object& displacements, const py::object& weights,
                     const char* base_name) {
  py::array b = AsArray(base, base_name);
  RequireReal(b, base_name);
  CheckShape(b, base_name, {-1, 3}, "(V, 3)");
  const py::ssize_t v = b.shape(0);
  CArrayD d = Float64Array(displacements, "morph_displacements", {-1, v, 3}, "(T, V, 3)");
  const py::ssize_t t = d.shape(0);
  CArrayD w = Float64Array(weights, "morph_weights", {t}, "(T,) with T from the displacements");
  CArrayD base64 = Float64Array(b, base_name, {v, 3}, "(V, 3)");
  Points3d out = Eigen::Map<const Points3d>(base64.data(), v, 3);
  for (py::ssize_t i = 0; i < t; ++i) {
    const double wi = w.data()[i];
    if (!std::isfinite(wi)) throw py::value_error("morph_weights: weight " + std::to_string(i) + " is not finite");
    if (wi != 0) out += wi * Eigen::Map<const Points3d>(d.data() + i * v * 3, v, 3);
  }
  if (!out.allFinite()) throw py::value_error("morph targets: the morphed " + std::string(base_name) + " hold NaN or Inf");
  py::array_t<double> result({v, py::ssize_t{3}});
  std::copy(out.data(), out.data() + out.size(), result.mutable_data());
  if (IsDtype<float>(b)) return py::array_t<float, py::array::forcecast>::ensure(result);
  return result;
}

}  // namespace

void BindSkin(py::module_& m) {
  m.attr("SKINNING_METHODS") = py::make_tuple("lbs", "dqs", "cor", "blend");
  static const std::string skin_doc = SkinDoc(R"doc(
Skins a mesh with any method: 'lbs', 'dqs', 'cor' (needs centers) or 'blend' (uses blend).

    centers: 'cor' only: (V, 3) centres of rotation (rotation_centers()), bind-time model space.
    blend: 'blend' only: a number or (V,) factors in [0, 1]: (1 - b) LBS + b DQS (default 0.5).
    morph_positions, morph_normals, morph_weights: glTF morph targets applied to positions and normals
        before skinning ((T, V, 3) displacements, (T,) weights; see apply_morph_targets). The morphed
        copies are made per call, so positions are not read in place.
)doc");
  m.def(
      "skin",
      [](const std::string& method, const py::object& skinning, const py::object& positions, const py::object& ji,
         const py::object& jw, const py::object& normals, const py::object& centers, const py::object& blend,
         const py::object& out, const py::object& out_normals, int threads, bool check_finite, bool reference,
         const py::object& morph_positions, const py::object& morph_normals, const py::object& morph_weights) {
        if (morph_weights.is_none()) {
          if (!morph_positions.is_none() || !morph_normals.is_none()) {
            throw py::value_error("morph_positions / morph_normals need morph_weights");
          }
          return Skin(ParseMethod(method), skinning, positions, ji, jw, normals, centers, blend, out, out_normals,
                      threads, check_finite, reference);
        }
        // Morph targets apply before skinning (glTF); the morphed copies are skinned as given.
        const py::object p = morph_positions.is_none() ? positions : py::object(ApplyMorph(positions, morph_positions, morph_weights, "positions"));
        const py::object n = normals.is_none() || morph_normals.is_none() ? normals
                                                                         : py::object(ApplyMorph(normals, morph_normals, morph_weights, "normals"));
        return Skin(ParseMethod(method), skinning, p, ji, jw, n, centers, blend, out, out_normals, threads,
                    check_finite, reference);
      },
      py::arg("method"), py::arg("skinning"), py::arg("positions"), py::arg("joint_indices"), py::arg("joint_weights"),
      py::kw_only(), py::arg("normals") = py::none(), py::arg("centers") = py::none(), py::arg("blend") = 0.5,
      py::arg("out") = py::none(), py::arg("out_normals") = py::none(), py::arg("threads") = 0,
      py::arg("check_finite") = true, py::arg("reference") = false, py::arg("morph_positions") = py::none(),
      py::arg("morph_normals") = py::none(), py::arg("morph_weights") = py::none(), skin_doc.c_str());
  m.def(
      "apply_morph_targets",
      [](const py::object& base, const py::object& displacements, const py::object& weights) {
        return ApplyMorph(base, displacements, weights, "base");
      },
      py::arg("base"), py::arg("displacements"), py::arg("weights"), R"doc(
glTF morph targets: base + sum_t weights[t] * displacements[t].

Args:
    base: (V, 3) positions or normals (float32 or float64; the result has the same dtype).
    displacements: (T, V, 3) (MeshPrimitive.morph_positions / morph_normals).
    weights: (T,) weights (Mesh.morph_weights, or Animation.sample_morph_weights); not clamped.

Returns:
    A new (V, 3) array (normals are not renormalised: skinning does that).
)doc");

  static const std::string lbs_doc = SkinDoc(R"doc(
Linear blend skinning: v' = sum_i w_i M_{j_i} v (normals through the blended matrix's cofactor).
)doc");
  m.def(
      "skin_lbs",
      [](const py::object& skinning, const py::object& positions, const py::object& ji, const py::object& jw,
         const py::object& normals, const py::object& out, const py::object& out_normals, int threads,
         bool check_finite, bool reference) {
        return Skin(SkinningMethod::kLbs, skinning, positions, ji, jw, normals, py::none(), py::none(), out,
                    out_normals, threads, check_finite, reference);
      },
      py::arg("skinning"), py::arg("positions"), py::arg("joint_indices"), py::arg("joint_weights"), py::kw_only(),
      py::arg("normals") = py::none(), py::arg("out") = py::none(), py::arg("out_normals") = py::none(),
      py::arg("threads") = 0, py::arg("check_finite") = true, py::arg("reference") = false, lbs_doc.c_str());

  static const std::string dqs_doc = SkinDoc(R"doc(
Dual quaternion skinning (Kavan et al. 2008): each matrix split into a rigid part (a unit dual
quaternion; rigsolve's quaternion arrays are x, y, z, w) and a stretch S = R^T A; the dual quaternions
are sign-aligned to the influence with the largest weight (first on ties), blended with the weights,
and normalised by the blended real part's norm; stretches blend linearly and apply first:
v' = R(q) (S v) + t.
)doc");
  m.def(
      "skin_dqs",
      [](const py::object& skinning, const py::object& positions, const py::object& ji, const py::object& jw,
         const py::object& normals, const py::object& out, const py::object& out_normals, int threads,
         bool check_finite, bool reference) {
        return Skin(SkinningMethod::kDqs, skinning, positions, ji, jw, normals, py::none(), py::none(), out,
                    out_normals, threads, check_finite, reference);
      },
      py::arg("skinning"), py::arg("positions"), py::arg("joint_indices"), py::arg("joint_weights"), py::kw_only(),
      py::arg("normals") = py::none(), py::arg("out") = py::none(), py::arg("out_normals") = py::none(),
      py::arg("threads") = 0, py::arg("check_finite") = true, py::arg("reference") = false, dqs_doc.c_str());

  static const std::string cor_doc = SkinDoc(R"doc(
Skinning with optimised centres of rotation (Le & Hodgins 2016): each vertex rotates by the normalised,
sign-aligned blend of its joints' rotation quaternions (computed internally; rigsolve's quaternion arrays
are x, y, z, w) about its centre p* and translates as LBS moves p*.

    centers: (V, 3) centres of rotation from rotation_centers(), bind-time model space, metres.
)doc");
  m.def(
      "skin_cor",
      [](const py::object& skinning, const py::object& positions, const py::object& ji, const py::object& jw,
         const py::object& centers, const py::object& normals, const py::object& out, const py::object& out_normals,
         int threads, bool check_finite, bool reference) {
        return Skin(SkinningMethod::kCor, skinning, positions, ji, jw, normals, centers, py::none(), out, out_normals,
                    threads, check_finite, reference);
      },
      py::arg("skinning"), py::arg("positions"), py::arg("joint_indices"), py::arg("joint_weights"), py::arg("centers"),
      py::kw_only(), py::arg("normals") = py::none(), py::arg("out") = py::none(), py::arg("out_normals") = py::none(),
      py::arg("threads") = 0, py::arg("check_finite") = true, py::arg("reference") = false, cor_doc.c_str());

  static const std::string blend_doc = SkinDoc(R"doc(
Per-vertex mix of LBS and DQS: v' = (1 - b) LBS(v) + b DQS(v) (the affine maps are mixed).

    blend: a number or (V,) factors in [0, 1] (0: LBS, 1: DQS; default 0.5).
)doc");
  m.def(
      "skin_blend",
      [](const py::object& skinning, const py::object& positions, const py::object& ji, const py::object& jw,
         const py::object& blend, const py::object& normals, const py::object& out, const py::object& out_normals,
         int threads, bool check_finite, bool reference) {
        return Skin(SkinningMethod::kBlend, skinning, positions, ji, jw, normals, py::none(), blend, out, out_normals,
                    threads, check_finite, reference);
      },
      py::arg("skinning"), py::arg("positions"), py::arg("joint_indices"), py::arg("joint_weights"),
      py::arg("blend") = 0.5, py::kw_only(), py::arg("normals") = py::none(), py::arg("out") = py::none(),
      py::arg("out_normals") = py::none(), py::arg("threads") = 0, py::arg("check_finite") = true,
      py::arg("reference") = false, blend_doc.c_str());

  const RotationCenterOptions defaults;
  m.def("rotation_centers", &RotationCenters, py::arg("positions"), py::arg("faces"), py::arg("joint_indices"),
        py::arg("joint_weights"), py::kw_only(), py::arg("sigma") = defaults.sigma,
        py::arg("min_weight") = defaults.min_weight, py::arg("threads") = defaults.threads, R"doc(
Optimised centres of rotation of every vertex (Le & Hodgins 2016, eq. 4-6), for skin_cor().

Args:
    positions: (V, 3) rest positions, bind-time model space, metres.
    faces: (F, 3) triangle vertex indices (any integer dtype).
    joint_indices, joint_weights: (V, k) influences (see skin_lbs).
    sigma: width of the weight-similarity kernel (the paper's 0.1).
    min_weight: weights below this are ignored when pairing joints.
    threads: worker threads (0: one per core).

Returns:
    (V, 3) float64 centres, bind-time model space. A vertex with no similar triangle gets its own position.

Slow for big meshes (O(V F) in the worst case): compute once per mesh and weights. The GIL is released.
)doc");

  m.def(
      "dense_weights",
      [](const py::object& ji, const py::object& jw, int num_joints) { return DenseWeights(ji, jw, num_joints); },
      py::arg("joint_indices"), py::arg("joint_weights"), py::arg("num_joints"),
      R"doc(
Sparse (V, k) influences to a dense (V, num_joints) float64 weight matrix (repeated joints add up).

Raises ValueError for negative / non-finite weights or an index with non-zero weight >= num_joints.
)doc");
  m.def("sparse_weights", &SparseWeights, py::arg("dense"), py::arg("max_influences") = 4, py::kw_only(),
        py::arg("normalize") = true, R"doc(
A dense (V, J) weight matrix to sparse influences: the max_influences largest weights of each row (ties
keep the lower joint index), renormalised to sum to one when normalize is true (all-zero rows stay zero).
Unused slots get joint 0 and weight 0.

Returns:
    (joint_indices (V, k) uint16, joint_weights (V, k) float32), k = max_influences.
)doc");
}

}  // namespace rigsolve::python
