// fitting/: weight fitting (weight_fit.h) and transform fitting (transform_fit.h), the two halves of
// SSDR, as functions: rigsolve.fit_weights and rigsolve.fit_transforms; and per-frame skinning matrices
// of a list of poses (skinning_matrices_per_frame), the skinning fit_weights takes.
//
// The C++ problems hold spans into their inputs for the duration of one call only, so unlike
// PoseFitter there is no fitter object: each call copies (or maps) the arrays into C++ containers,
// releases the GIL, fits, and returns new arrays and a report. Options: an OptionTable per struct
// (registered as default_options("weight_fit") and ("transform_fit")); the arrays and the callable
// are named keyword arguments. Progress: the C++ std::function<bool(double)> calls the fit's
// PythonCallback with the fraction done, on the calling thread, so every batch also checks Ctrl-C.
#include <pybind11/stl.h>

#include <algorithm>
#include <thread>

#include "callbacks.h"
#include "common.h"
#include "fit_arrays.h"
#include "options.h"
#include "rigsolve/fitting/transform_fit.h"
#include "rigsolve/fitting/weight_fit.h"
#include "rigsolve/rig/fk.h"
#include "types.h"

namespace rigsolve::python {
namespace {

const std::vector<std::pair<std::string, SkinningMethod>>& Methods() {
  static const std::vector<std::pair<std::string, SkinningMethod>> m = {{"lbs", SkinningMethod::kLbs},
                                                                        {"dqs", SkinningMethod::kDqs}};
  return m;
}

const OptionTable<WeightFitOptions>& WeightTable() {
  using O = WeightFitOptions;
  static const OptionTable<O> t =
      OptionTable<O>()
          .AddEnum("method", &O::method, Methods(), "the skinning the frames are explained by")
          .Add("max_influences", &O::max_influences, "k, 1 .. 8 non-zero weights per vertex")
          .Add("num_candidates", &O::num_candidates, "joints in a vertex's first candidate set; 0: 2k, else >= k")
          .Add("smoothness", &O::smoothness, ">= 0, Laplacian weight smoothing (needs triangles)")
          .Add("max_sweeps", &O::max_sweeps, ">= 1 Gauss-Seidel sweeps when smoothing")
          .Add("sweep_tolerance", &O::sweep_tolerance, "stop sweeping when no weight changes by more")
          .Add("max_dqs_iterations", &O::max_dqs_iterations, ">= 1 LM iterations per vertex and DQS solve")
          .AddEnum("backend", &O::backend, {{"builtin", FitBackend::kBuiltin}, {"ceres", FitBackend::kCeres}},
                   "the solver: 'builtin' (rigsolve's active set / LM, faster) or 'ceres' (a ceres::Problem per vertex)")
          .Add("max_ceres_iterations", &O::max_ceres_iterations, ">= 1 Ceres iterations per vertex and solve")
          .Add("report_rmse_before", &O::report_rmse_before, "False: report.rmse_before is 0 (saves a pass)")
          .AddCustom(
              "num_threads", "int: >= 1, or 0 for every core", [](O& o, py::handle v) { o.num_threads = ParseThreadCount(v); },
              [](const O& o) -> py::object { return py::int_(o.num_threads); },
              "threads (results are identical for every count)");
  return t;
}

const OptionTable<TransformFitOptions>& TransformTable() {
  using O = TransformFitOptions;
  static const OptionTable<O> t =
      OptionTable<O>()
          .AddEnum("method", &O::method, Methods(), "the skinning the frames are explained by")
          .Add("max_sweeps", &O::max_sweeps, ">= 0 SSDR bone-by-bone sweeps per frame")
          .Add("sweep_tolerance", &O::sweep_tolerance, "stop sweeping when the error falls by less (relative)")
          .Add("refine", &O::refine, "Levenberg-Marquardt over all bones after the sweeps (J <= 96)")
          .Add("max_refine_iterations", &O::max_refine_iterations, ">= 1")
          .AddCustom(
              "num_threads", "int: >= 1, or 0 for every core", [](O& o, py::handle v) { o.num_threads = ParseThreadCount(v); },
              [](const O& o) -> py::object { return py::int_(o.num_threads); },
              "threads over frames (results are identical for every count)");
  return t;
}

// Removes `key` from kwargs and returns it (None when absent).
py::object Take(py::kwargs& kw, const char* key) {
  if (!kw.contains(key)) return py::none();
  py::object v = kw[key];
  PyDict_DelItemString(kw.ptr(), key);
  return v;
}

// (F, J, 4, 4) or (F, J, 3, 4): F lists of J affine maps.
std::vector<std::vector<Affine3<double>>> FrameAffines(const py::object& obj, const std::string& name, py::ssize_t f,
                                                       py::ssize_t j) {
  py::array a = AsArray(obj, name);
  RequireReal(a, name);
  if (a.ndim() != 4 || a.shape(0) != f || (j >= 0 && a.shape(1) != j) || (a.shape(2) != 4 && a.shape(2) != 3) ||
      a.shape(3) != 4) {
    throw py::value_error(name + ": expected (F, J, 4, 4) or (F, J, 3, 4) with F = " + std::to_string(f) +
                          (j >= 0 ? " and J = " + std::to_string(j) : std::string()) + ", got " + ShapeString(a));
  }
  std::vector<std::vector<Affine3<double>>> out;
  out.reserve(f);
  for (py::ssize_t i = 0; i < f; ++i) {
    out.push_back(ArrayToAffines(py::object(a[py::int_(i)]), name + "[" + std::to_string(i) + "]", a.shape(1)));
  }
  return out;
}


// (V, k) joint indices + weights as SkinWeights with V rows.
SkinWeights WeightsToCpp(const py::object& joint_indices, const py::object& joint_weights, py::ssize_t v,
                         const std::string& name) {
  auto ji = CanonJointIndices(joint_indices).cast<py::array_t<uint16_t, py::array::c_style>>();
  auto jw = CanonJointWeights(joint_weights).cast<py::array_t<float, py::array::c_style>>();
  CheckShape(ji, name + " joint_indices", {v, -1}, "(V, k)");
  CheckShape(jw, name + " joint_weights", {v, ji.shape(1)}, "(V, k) like joint_indices");
  SkinWeights w;
  w.influences = static_cast<int>(ji.shape(1));
  w.joints.assign(ji.data(), ji.data() + ji.size());
  w.weights.assign(jw.data(), jw.data() + jw.size());
  return w;
}

// A (n,) mask of bools or integers (non-zero: set) as bytes; empty for None.
std::vector<uint8_t> MaskToCpp(const py::object& obj, const std::string& name, const char* text) {
  if (obj.is_none()) return {};
  py::array a = AsArray(obj, name);
  const char kind = a.dtype().kind();
  if (kind != 'b' && kind != 'i' && kind != 'u') {
    throw py::type_error(name + ": expected a bool or integer array, got dtype " + py::str(a.dtype()).cast<std::string>());
  }
  CheckShape(a, name, {-1}, text);
  auto b = py::array_t<uint8_t, py::array::c_style | py::array::forcecast>::ensure(a.attr("__ne__")(0));
  return std::vector<uint8_t>(b.data(), b.data() + b.size());
}

std::vector<double> ConfidenceToCpp(const py::object& obj) {
  if (obj.is_none()) return {};
  CArrayD c = Float64Array(obj, "confidence", {-1}, "(V,)");
  return std::vector<double>(c.data(), c.data() + c.size());
}

py::object CheckedProgress(py::object progress) {
  if (!progress.is_none() && !PyCallable_Check(progress.ptr())) {
    throw py::type_error("progress: expected a callable or None");
  }
  return progress;
}

py::tuple FitWeightsPy(const py::object& rest, const py::object& skinning, const py::object& frames, py::kwargs kw) {
  py::object triangles = Take(kw, "triangles"), confidence = Take(kw, "confidence"), initial = Take(kw, "initial"),
             locked = Take(kw, "locked"), joint_mask = Take(kw, "joint_mask"), candidates = Take(kw, "candidates");
  py::object progress = CheckedProgress(Take(kw, "progress"));
  WeightFitOptions options;
  WeightTable().Apply(kw, &options, "fit_weights");

  const Points3d r = RestPoints(rest);
  const py::ssize_t v = r.rows();
  const std::vector<Points3d> f = FramePoints(frames, v);
  const std::vector<std::vector<Affine3<double>>> m =
      FrameAffines(skinning, "skinning", static_cast<py::ssize_t>(f.size()), -1);
  const std::vector<double> conf = ConfidenceToCpp(confidence);
  std::vector<uint32_t> tri;
  if (!triangles.is_none()) {
    auto t = Int64Array(triangles, "triangles", {-1, 3}, "(T, 3)");
    for (py::ssize_t i = 0; i < t.size(); ++i) {
      const int64_t x = t.data()[i];
      if (x < 0 || x >= v) throw py::value_error("triangles: index " + std::to_string(x) + " outside [0, V)");
      tri.push_back(static_cast<uint32_t>(x));
    }
  }
  SkinWeights init;
  if (!initial.is_none()) {
    if (!py::isinstance<py::tuple>(initial) || py::len(initial) != 2) {
      throw py::type_error("initial: expected a (joint_indices, joint_weights) tuple or None");
    }
    init = WeightsToCpp(initial[py::int_(0)], initial[py::int_(1)], v, "initial");
  }
  const std::vector<uint8_t> lock = MaskToCpp(locked, "locked", "(V,)");
  const std::vector<uint8_t> mask = MaskToCpp(joint_mask, "joint_mask", "(J,)");
  std::vector<uint16_t> cand;
  int per_vertex = 0;
  if (!candidates.is_none()) {
    py::array a = AsArray(candidates, "candidates");
    RequireInteger(a, "candidates");
    auto c = Int64Array(a, "candidates", {v, -1}, "(V, c)");
    per_vertex = static_cast<int>(c.shape(1));
    for (py::ssize_t i = 0; i < c.size(); ++i) {
      const int64_t x = c.data()[i];
      if (x < -1 || x >= kNoCandidate) throw py::value_error("candidates: " + std::to_string(x) + " outside [-1, 65535)");
      cand.push_back(x < 0 ? kNoCandidate : static_cast<uint16_t>(x));
    }
  }

  WeightFitProblem problem;
  problem.rest = &r;
  problem.skinning = m;
  problem.frames = f;
  problem.confidence = conf;
  problem.triangles = tri;
  problem.initial = initial.is_none() ? nullptr : &init;
  problem.locked = lock;
  problem.joint_mask = mask;
  problem.candidates = cand;
  problem.candidates_per_vertex = per_vertex;

  PythonCallback callback(progress);
  options.progress = [&callback](double fraction) { return callback(fraction); };
  SkinWeights weights;
  WeightFitReport report;
  Status status;
  {
    py::gil_scoped_release release;
    status = FitWeights(problem, options, &weights, &report);
  }
  callback.RethrowIfFailed();  // the callback's exception, or KeyboardInterrupt after Ctrl-C
  ThrowIfError(status);
  const py::ssize_t k = weights.influences;
  return py::make_tuple(AdoptArray<uint16_t>(std::move(weights.joints), {v, k}),
                        AdoptArray<float>(std::move(weights.weights), {v, k}), report);
}

py::tuple FitTransformsPy(const py::object& rest, const py::object& joint_indices, const py::object& joint_weights,
                          const py::object& frames, py::kwargs kw) {
  py::object confidence = Take(kw, "confidence"), initial = Take(kw, "initial"),
             locked = Take(kw, "locked_joints"), num_joints = Take(kw, "num_joints");
  py::object progress = CheckedProgress(Take(kw, "progress"));
  TransformFitOptions options;
  TransformTable().Apply(kw, &options, "fit_transforms");

  const Points3d r = RestPoints(rest);
  const py::ssize_t v = r.rows();
  const SkinWeights w = WeightsToCpp(joint_indices, joint_weights, v, "");
  const std::vector<Points3d> f = FramePoints(frames, v);
  const std::vector<double> conf = ConfidenceToCpp(confidence);
  std::vector<std::vector<Affine3<double>>> init;
  if (!initial.is_none()) init = FrameAffines(initial, "initial", static_cast<py::ssize_t>(f.size()), -1);
  const std::vector<uint8_t> lock = MaskToCpp(locked, "locked_joints", "(J,)");

  TransformFitProblem problem;
  problem.rest = &r;
  problem.weights = &w;
  problem.frames = f;
  problem.confidence = conf;
  problem.initial = init;
  problem.locked_joints = lock;
  if (!num_joints.is_none()) {
    if (py::isinstance<py::bool_>(num_joints) || !PyIndex_Check(num_joints.ptr())) {
      throw py::type_error("num_joints: expected int, got " + TypeNameOf(num_joints));
    }
    problem.num_joints = num_joints.cast<int>();
  }

  PythonCallback callback(progress);
  options.progress = [&callback](double fraction) { return callback(fraction); };
  std::vector<std::vector<Affine3<double>>> transforms;
  TransformFitReport report;
  Status status;
  {
    py::gil_scoped_release release;
    status = FitTransforms(problem, options, &transforms, &report);
  }
  callback.RethrowIfFailed();
  ThrowIfError(status);
  const py::ssize_t j = transforms.empty() ? 0 : static_cast<py::ssize_t>(transforms[0].size());
  return py::make_tuple(FrameAffinesToArray(transforms, j), report);
}

}  // namespace

void BindWeightFit(py::module_& m) {
  AddDefaultOptions("weight_fit", [] {
    py::dict d = WeightTable().ToDict(WeightFitOptions{});
    for (const char* k : {"triangles", "confidence", "initial", "locked", "joint_mask", "candidates", "progress"}) {
      d[k] = py::none();
    }
    return d;
  });
  AddDefaultOptions("transform_fit", [] {
    py::dict d = TransformTable().ToDict(TransformFitOptions{});
    d["num_joints"] = TransformFitProblem{}.num_joints;
    for (const char* k : {"confidence", "initial", "locked_joints", "progress"}) d[k] = py::none();
    return d;
  });

  m.def(
      "skinning_matrices_per_frame",
      [](const Skeleton& s, const py::object& poses) {
        const py::ssize_t j = s.num_joints();
        std::vector<std::vector<Affine3<double>>> out;
        std::vector<Affine3<double>> model(j);
        size_t i = 0;
        for (py::handle h : poses) {
          const std::string where = "poses[" + std::to_string(i++) + "]";
          if (!py::isinstance<PyPose>(h)) throw py::type_error(where + ": expected a rigsolve.Pose, got " + TypeNameOf(h));
          const std::vector<Transform<double>> local = PoseToCpp(h.cast<const PyPose&>(), j, where);
          LocalToModel<double>(s, local, model);
          out.emplace_back(j);
          SkinningMatrices<double>(s, model, out.back());
        }
        return FrameAffinesToArray(out, j);
      },
      py::arg("skeleton"), py::arg("poses"), R"doc(
Skinning matrices of F poses (fit_weights' `skinning`): skinning_matrices(skeleton, pose) per pose.

Args:
    skeleton: the joint hierarchy (with its inverse bind matrices).
    poses: a sequence of F Poses with J joints (rotations: unit quaternions in x, y, z, w order), e.g.
        [animation.sample(skeleton, t) for t in times].

Returns:
    (F, J, 4, 4) float64: [f, j] maps a bind-time model-space vertex to frame f's posed model space
    under joint j alone (model @ inverse_binds[j]).
)doc");

  py::class_<WeightFitReport>(m, "WeightFitReport", R"doc(
What fit_weights achieved. termination: 'converged', 'max_sweeps' or 'cancelled' (the progress
callback stopped the fit after the first pass: the weights are the last finished stage's).
Errors in model-space units (metres), over every vertex and frame, unweighted by confidence:
rmse_before (with `initial`, else every vertex bound rigidly to its best joint), rmse_after,
max_error (after); bbox_diagonal: of the rest mesh; vertex_rmse: (V,) float64 after, over the
frames; sweep_rmse: (1 + sweeps,) float64, the RMSE after the first pass and after each
Gauss-Seidel sweep (the last is rmse_after); time_seconds; sweeps: Gauss-Seidel sweeps run (0
without smoothness); iterations:
active-set changes (LBS) and LM steps (DQS) summed over vertices; num_degenerate, num_pruned,
num_locked: vertex counts (weight_fit.h); backend: 'builtin' or 'ceres'; on Ceres, the per-vertex
solves that ended ceres_converged, ceres_no_convergence (iteration cap) or ceres_failed, and
ceres_report (the BriefReport of the vertex with the most iterations; '' on the builtin backend).
)doc")
      .def_property_readonly("termination",
                             [](const WeightFitReport& r) { return std::string(WeightFitTerminationName(r.termination)); })
      .def_readonly("rmse_before", &WeightFitReport::rmse_before)
      .def_readonly("rmse_after", &WeightFitReport::rmse_after)
      .def_readonly("max_error", &WeightFitReport::max_error)
      .def_readonly("bbox_diagonal", &WeightFitReport::bbox_diagonal)
      .def_property_readonly("vertex_rmse", [](const WeightFitReport& r) { return DoubleArray(r.vertex_rmse); },
                             "(V,) float64 metres.")
      .def_property_readonly("sweep_rmse", [](const WeightFitReport& r) { return DoubleArray(r.sweep_rmse); },
                             "(1 + sweeps,) float64 metres: after the first pass, then after each sweep.")
      .def_readonly("time_seconds", &WeightFitReport::time_seconds)
      .def_readonly("sweeps", &WeightFitReport::sweeps)
      .def_readonly("iterations", &WeightFitReport::iterations)
      .def_readonly("num_degenerate", &WeightFitReport::num_degenerate)
      .def_readonly("num_pruned", &WeightFitReport::num_pruned)
      .def_readonly("num_locked", &WeightFitReport::num_locked)
      .def_property_readonly("backend", [](const WeightFitReport& r) { return std::string(FitBackendName(r.backend)); })
      .def_readonly("ceres_converged", &WeightFitReport::ceres_converged)
      .def_readonly("ceres_no_convergence", &WeightFitReport::ceres_no_convergence)
      .def_readonly("ceres_failed", &WeightFitReport::ceres_failed)
      .def_readonly("ceres_report", &WeightFitReport::ceres_report)
      .def("__repr__", [](const WeightFitReport& r) {
        char buf[192];
        std::snprintf(buf, sizeof buf, "WeightFitReport('%s', rmse_before=%.4g, rmse_after=%.4g, sweeps=%d)",
                      WeightFitTerminationName(r.termination), r.rmse_before, r.rmse_after, r.sweeps);
        return std::string(buf);
      });

  py::class_<TransformFitReport>(m, "TransformFitReport", R"doc(
What fit_transforms achieved, in model-space units (metres): rmse_before (at the start: `initial`, or
each bone's rigid Kabsch fit), rmse_after, max_error (after), frame_rmse ((F,) float64 after);
time_seconds; sweeps and refine_iterations summed over frames; num_unsupported_joints: joints that
influence no vertex (kept at their start).
)doc")
      .def_readonly("rmse_before", &TransformFitReport::rmse_before)
      .def_readonly("rmse_after", &TransformFitReport::rmse_after)
      .def_readonly("max_error", &TransformFitReport::max_error)
      .def_property_readonly("frame_rmse", [](const TransformFitReport& r) { return DoubleArray(r.frame_rmse); },
                             "(F,) float64 metres.")
      .def_readonly("time_seconds", &TransformFitReport::time_seconds)
      .def_readonly("sweeps", &TransformFitReport::sweeps)
      .def_readonly("refine_iterations", &TransformFitReport::refine_iterations)
      .def_readonly("num_unsupported_joints", &TransformFitReport::num_unsupported_joints)
      .def("__repr__", [](const TransformFitReport& r) {
        char buf[160];
        std::snprintf(buf, sizeof buf, "TransformFitReport(rmse_before=%.4g, rmse_after=%.4g, %zu frames)",
                      r.rmse_before, r.rmse_after, r.frame_rmse.size());
        return std::string(buf);
      });

  const std::string weight_doc = R"doc(
Skinning weights from a rest mesh, per-frame skinning matrices and observed frames (weight_fit.h):
per vertex, the weights (>= 0, summing to one, at most max_influences non-zero) whose LBS or DQS best
explains the vertex's observed trajectory, optionally smoothed over the triangles' edges.

fit_weights(rest, skinning, frames, **options) -> (joint_indices, joint_weights, report)

Args:
    rest: (V, 3) bind-time model-space vertices, metres.
    skinning: (F, J, 4, 4) or (F, J, 3, 4) skinning matrices per frame (model @ inverse bind:
        skinning_matrices_per_frame(skeleton, poses)).
    frames: (F, V, 3) observed posed model-space positions, metres (or a list of F (V, 3) arrays).

Keyword options (defaults from the C++ WeightFitOptions; rigsolve.default_options('weight_fit')):
)doc" + WeightTable().Doc(WeightFitOptions{}) +
                                 R"doc(    triangles ((T, 3) int array; default None): the edges smoothness acts on
    confidence ((V,) array; default None): per vertex >= 0 (None: all 1)
    initial ((joint_indices, joint_weights) (V, k0) pair; default None): a start and extra candidates per
        vertex, the rows kept at locked vertices, and rmse_before's weights
    locked ((V,) bool array; default None): True keeps the vertex's `initial` row (renormalised)
    joint_mask ((J,) bool array; default None): False excludes a joint everywhere
    candidates ((V, c) int array; default None): the joints each vertex may use (-1 in unused slots)
    progress (callable; default None): progress(fraction) with the fraction done (0 .. 1) between batches
        of vertices; returning False stops the fit

Returns:
    (joint_indices (V, k) uint16, joint_weights (V, k) float32, WeightFitReport): k = max_influences,
    slots by decreasing weight, unused slots joint 0 weight 0. A stop by the callback after the first
    pass returns normally with report.termination == 'cancelled'.

Raises:
    ValueError: invalid options or arrays (the C++ message: counts that disagree, NaN/Inf, indices out
        of range, a joint_mask excluding every joint). TypeError: an unknown keyword, a value or dtype of
        the wrong type. RuntimeError: the callback stopped the fit before every vertex had weights.
    KeyboardInterrupt: Ctrl-C during the fit; an exception raised by the callback is re-raised.

The GIL is released during the fit.
)doc";
  m.def("fit_weights", &FitWeightsPy, py::arg("rest"), py::arg("skinning"), py::arg("frames"), weight_doc.c_str());

  const std::string transform_doc = R"doc(
Rigid bone transforms per frame with the skinning weights fixed (transform_fit.h, the transform half
of SSDR): per frame, rigid skinning matrices M_j (rotation and translation) minimising the LBS or DQS
error of the observed positions; frames are independent.

fit_transforms(rest, joint_indices, joint_weights, frames, **options) -> (transforms, report)

Args:
    rest: (V, 3) bind-time model-space vertices, metres.
    joint_indices, joint_weights: (V, k) fixed skin influences (rows summing to one).
    frames: (F, V, 3) observed posed model-space positions, metres (or a list of F (V, 3) arrays).

Keyword options (defaults from the C++ TransformFitOptions; rigsolve.default_options('transform_fit')):
)doc" + TransformTable().Doc(TransformFitOptions{}) +
                                    R"doc(    num_joints (int; default 0): J; 0: from `initial`, else 1 + the largest joint used
    confidence ((V,) array; default None): per vertex >= 0 (None: all 1)
    initial ((F, J, 4, 4) or (F, J, 3, 4) array; default None): skinning matrices to start from (their
        rigid parts)
    locked_joints ((J,) bool array; default None): True keeps the joint's `initial` matrices exactly
    progress (callable; default None): progress(fraction) with the fraction of frames done; returning
        False stops the fit (RuntimeError)

Returns:
    (transforms (F, J, 4, 4) float64 rigid skinning matrices, bind-time to posed model space,
    TransformFitReport).

Raises:
    ValueError: invalid options or arrays (the C++ message). TypeError: an unknown keyword or a value of
    the wrong type. RuntimeError: stopped by the callback. KeyboardInterrupt: Ctrl-C during the fit.

The GIL is released during the fit.
)doc";
  m.def("fit_transforms", &FitTransformsPy, py::arg("rest"), py::arg("joint_indices"), py::arg("joint_weights"),
        py::arg("frames"), transform_doc.c_str());
}

}  // namespace rigsolve::python
