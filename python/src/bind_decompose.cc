// fitting/: skinning decomposition (decompose.h) as a function, rigsolve.decompose: bones, weights and
// per-frame bone transforms from a mesh sequence alone, optionally a skeleton and poses inferred from
// them; the progress record, the per-iteration record, the report and the result.
//
// Like fit_weights, no solver object: DecomposeProblem holds spans into its inputs for one call only,
// so each call copies the arrays into C++ containers, releases the GIL, decomposes and returns a new
// DecomposeResult. Options: an OptionTable of DecomposeOptions (default_options("decompose"));
// triangles and progress are named keyword arguments. Progress: the C++ callback calls the call's
// PythonCallback with a DecomposeProgress after every iteration, so each iteration also checks Ctrl-C.
#include <pybind11/stl.h>

#include <algorithm>
#include <cstdio>
#include <memory>
#include <thread>

#include "callbacks.h"
#include "common.h"
#include "fit_arrays.h"
#include "options.h"
#include "rigsolve/fitting/decompose.h"
#include "types.h"

namespace rigsolve::python {
namespace {

const OptionTable<DecomposeOptions>& DecomposeTable() {
  using O = DecomposeOptions;
  static const OptionTable<O> t =
      OptionTable<O>()
          .Add("num_bones", &O::num_bones, "B, 1 .. V bones to find (required)")
          .AddEnum("method", &O::method, {{"lbs", SkinningMethod::kLbs}, {"dqs", SkinningMethod::kDqs}},
                   "the skinning the frames are explained by")
          .AddEnum("backend", &O::backend, {{"builtin", FitBackend::kBuiltin}, {"ceres", FitBackend::kCeres}},
                   "the solver of every step: 'builtin' (faster) or 'ceres'")
          .Add("max_influences", &O::max_influences, "k, 1 .. 8 non-zero weights per vertex")
          .Add("smoothness", &O::smoothness, ">= 0, Laplacian weight smoothing (needs triangles)")
          .Add("max_iterations", &O::max_iterations, ">= 1 weight/transform alternations")
          .Add("tolerance", &O::tolerance, ">= 0, relative RMSE improvement that counts as progress")
          .Add("patience", &O::patience, ">= 1 iterations without progress before stopping")
          .Add("acceleration_depth", &O::acceleration_depth, "0 .. 20 Anderson acceleration history (0: off)")
          .Add("max_bone_swaps", &O::max_bone_swaps, ">= 0 bone swap trials out of local minima (0: off)")
          .Add("init_iterations", &O::init_iterations, ">= 1 k-means iterations per cluster split")
          .Add("init_oversegment", &O::init_oversegment, "1 .. 8: clusters split before merging down, x num_bones")
          .Add("min_cluster_size", &O::min_cluster_size, "0: max(4, V / (20 B)); else >= 1 vertices")
          .Add("neighbours", &O::neighbours, ">= 1 nearest rest neighbours per vertex without triangles")
          .Add("seed", &O::seed, "the clustering's random seed (deterministic for a seed)")
          .Add("hierarchy", &O::hierarchy, "infer a joint tree and re-fit the poses with it as a constraint")
          .Add("root_bone", &O::root_bone, "the hierarchy's root bone, -1: the bone with the most weight")
          .Add("hierarchy_iterations", &O::hierarchy_iterations, ">= 0 weight/pose alternations after the first pose fit")
          .Add("pose_max_iterations", &O::pose_max_iterations, ">= 1 PoseFitter iterations per frame")
          .AddCustom(
              "num_threads", "int: >= 1, or 0 for every core",
              [](O& o, py::handle v) { o.num_threads = ParseThreadCount(v); },
              [](const O& o) -> py::object { return py::int_(o.num_threads); },
              "threads (results are identical for every count)");
  return t;
}

// What rigsolve.decompose returns: the C++ result as numpy arrays and the module's Skeleton / Pose.
struct PyDecomposeResult {
  py::object joint_indices, joint_weights, transforms, bone_rest, parents, skeleton;
  py::list poses;
  DecomposeReport report;
};


PyDecomposeResult DecomposePy(const py::object& rest, const py::object& frames, const py::object& triangles,
                              const py::object& progress, const py::kwargs& kw) {
  if (!progress.is_none() && !PyCallable_Check(progress.ptr())) {
    throw py::type_error("progress: expected a callable or None");
  }
  DecomposeOptions options;
  DecomposeTable().Apply(kw, &options, "decompose");

  const Points3d r = RestPoints(rest);
  const py::ssize_t v = r.rows();
  const std::vector<Points3d> f = FramePoints(frames, v);
  std::vector<uint32_t> tri;
  if (!triangles.is_none()) {
    auto t = Int64Array(triangles, "triangles", {-1, 3}, "(T, 3)");
    for (py::ssize_t i = 0; i < t.size(); ++i) {
      const int64_t x = t.data()[i];
      if (x < 0 || x >= v) throw py::value_error("triangles: index " + std::to_string(x) + " outside [0, V)");
      tri.push_back(static_cast<uint32_t>(x));
    }
  }

  DecomposeProblem problem;
  problem.rest = &r;
  problem.frames = f;
  problem.triangles = tri;

  PythonCallback callback(progress);
  options.progress = [&callback](const DecomposeProgress& p) { return callback(p); };
  DecomposeResult result;
  Status status;
  {
    py::gil_scoped_release release;
    status = Decompose(problem, options, &result);
  }
  callback.RethrowIfFailed();  // the callback's exception, or KeyboardInterrupt after Ctrl-C
  ThrowIfError(status);

  PyDecomposeResult out;
  const py::ssize_t k = result.weights.influences;
  out.joint_indices = AdoptArray<uint16_t>(std::move(result.weights.joints), {v, k});
  out.joint_weights = AdoptArray<float>(std::move(result.weights.weights), {v, k});
  const py::ssize_t nb = static_cast<py::ssize_t>(result.bone_rest.size());
  out.transforms = FrameAffinesToArray(result.transforms, nb);
  out.bone_rest = AffinesToArray(result.bone_rest);
  if (result.skeleton.num_joints() == 0) {  // not built (decompose.h builds one in every stage it ends at)
    out.parents = py::none();
    out.skeleton = py::none();
  } else {
    out.parents = AdoptArray<int32_t>(std::vector<int32_t>(result.parents.begin(), result.parents.end()),
                                      {static_cast<py::ssize_t>(result.parents.size())});
    out.skeleton = py::cast(std::make_shared<Skeleton>(std::move(result.skeleton)));
  }
  for (const Pose& p : result.poses) out.poses.append(py::cast(PoseFromCpp(p)));
  out.report = std::move(result.report);
  return out;
}

}  // namespace

void BindDecompose(py::module_& m) {
  AddDefaultOptions("decompose", [] {
    py::dict d = DecomposeTable().ToDict(DecomposeOptions{});
    d["triangles"] = py::none();
    d["progress"] = py::none();
    return d;
  });

  py::class_<DecomposeProgress>(m, "DecomposeProgress",
                                "What the progress callback of decompose receives after every iteration.")
      .def_readonly("stage", &DecomposeProgress::stage, "'init', 'alternate' or 'hierarchy'.")
      .def_readonly("iteration", &DecomposeProgress::iteration, "Within the stage.")
      .def_readonly("rmse", &DecomposeProgress::rmse, "After this iteration, metres.")
      .def_readonly("rmse_relative", &DecomposeProgress::rmse_relative,
                    "rmse divided by the rest bounding-box diagonal.")
      .def("__repr__", [](const DecomposeProgress& p) {
        char buf[160];
        std::snprintf(buf, sizeof buf, "DecomposeProgress('%s', iteration=%d, rmse=%.4g)", p.stage.c_str(), p.iteration,
                      p.rmse);
        return std::string(buf);
      });

  py::class_<DecomposeIteration>(m, "DecomposeIteration", "One iteration of a decomposition (DecomposeReport.iterations).")
      .def_readonly("stage", &DecomposeIteration::stage, "'init', 'alternate' or 'hierarchy'.")
      .def_readonly("iteration", &DecomposeIteration::iteration, "Within the stage.")
      .def_readonly("rmse", &DecomposeIteration::rmse, "After the iteration, metres.")
      .def_readonly("seconds", &DecomposeIteration::seconds, "Time of this iteration.")
      .def("__repr__", [](const DecomposeIteration& it) {
        char buf[160];
        std::snprintf(buf, sizeof buf, "DecomposeIteration('%s', %d, rmse=%.4g)", it.stage.c_str(), it.iteration,
                      it.rmse);
        return std::string(buf);
      });

  py::class_<DecomposeReport>(m, "DecomposeReport", R"doc(
What decompose achieved, in model-space units (metres) over every vertex and frame: iterations
(list[DecomposeIteration], each with stage 'init', 'alternate' or 'hierarchy', iteration, rmse,
seconds; iteration_rmse and iteration_stages give them as an (n,) float64 array and a list);
bbox_diagonal (of the rest mesh); rmse_init (after clustering into rigid parts), rmse_free (after
the alternation), rmse_hierarchy (after the constrained fit, hierarchy only), rmse (final), max_error
(final, largest |skinned - observed|), vertex_rmse ((V,) float64, final, over the frames);
num_bones_used (bones with some weight), num_reseeded (bones re-seeded during the alternation),
num_rejected_extrapolations (Anderson steps dropped because they raised the error), num_bone_swaps
(bone swaps kept);
stopped (the progress callback stopped the decomposition); hierarchy only: joint_drift ((B,) float64,
per joint in skeleton order the RMS over frames of |T_parent c - T_child c| with the free transforms,
0 for the root) and max_joint_drift; time_init, time_alternate, time_hierarchy, time_total (seconds).
)doc")
      .def_readonly("iterations", &DecomposeReport::iterations)
      .def_property_readonly("iteration_rmse",
                             [](const DecomposeReport& r) {
                               std::vector<double> v;
                               for (const auto& it : r.iterations) v.push_back(it.rmse);
                               return DoubleArray(v);
                             },
                             "(n,) float64 metres, one per iteration.")
      .def_property_readonly("iteration_stages",
                             [](const DecomposeReport& r) {
                               std::vector<std::string> s;
                               for (const auto& it : r.iterations) s.push_back(it.stage);
                               return s;
                             })
      .def_readonly("bbox_diagonal", &DecomposeReport::bbox_diagonal)
      .def_readonly("rmse_init", &DecomposeReport::rmse_init)
      .def_readonly("rmse_free", &DecomposeReport::rmse_free)
      .def_readonly("rmse_hierarchy", &DecomposeReport::rmse_hierarchy)
      .def_readonly("rmse", &DecomposeReport::rmse)
      .def_readonly("max_error", &DecomposeReport::max_error)
      .def_property_readonly("vertex_rmse", [](const DecomposeReport& r) { return DoubleArray(r.vertex_rmse); },
                             "(V,) float64 metres.")
      .def_readonly("num_bones_used", &DecomposeReport::num_bones_used)
      .def_readonly("num_reseeded", &DecomposeReport::num_reseeded)
      .def_readonly("num_rejected_extrapolations", &DecomposeReport::num_rejected_extrapolations)
      .def_readonly("num_bone_swaps", &DecomposeReport::num_bone_swaps)
      .def_readonly("stopped", &DecomposeReport::stopped)
      .def_property_readonly("joint_drift", [](const DecomposeReport& r) { return DoubleArray(r.joint_drift); },
                             "(B,) float64 metres (hierarchy only; else empty).")
      .def_readonly("max_joint_drift", &DecomposeReport::max_joint_drift)
      .def_readonly("time_init", &DecomposeReport::time_init)
      .def_readonly("time_alternate", &DecomposeReport::time_alternate)
      .def_readonly("time_hierarchy", &DecomposeReport::time_hierarchy)
      .def_readonly("time_total", &DecomposeReport::time_total)
      .def("__repr__", [](const DecomposeReport& r) {
        char buf[192];
        std::snprintf(buf, sizeof buf, "DecomposeReport(rmse=%.4g, bones_used=%d, %zu iterations%s)", r.rmse,
                      r.num_bones_used, r.iterations.size(), r.stopped ? ", stopped" : "");
        return std::string(buf);
      });

  py::class_<PyDecomposeResult>(m, "DecomposeResult", R"doc(
What decompose returns (B bones, F frames, V vertices, k influences):
joint_indices, joint_weights: (V, k) uint16 bone indices and float32 weights (summing to one);
transforms: (F, B, 4, 4) float64 rigid skinning matrices (rest model space -> frame f's posed model
space; with hierarchy, those of the fitted poses);
bone_rest: (B, 4, 4) float64 bone rest frames in model space (with hierarchy the joint positions, else
the bones' weighted centroids; identity rotations): bone b's model transform at frame f is
transforms[f, b] @ bone_rest[b];
parents: (B,) int32 bone parents (-1 for a root; parents before children): with hierarchy a tree,
without it a forest (every bone a root);
skeleton: a Skeleton with joint j = bone j, named 'bone_j' (the inferred tree with hierarchy, else
the forest of free bones at bone_rest);
poses: F Poses of the skeleton (local TRS; quaternions x, y, z, w): with hierarchy the fitted poses,
else each free bone's model transform;
report: a DecomposeReport.
)doc")
      .def_readonly("joint_indices", &PyDecomposeResult::joint_indices)
      .def_readonly("joint_weights", &PyDecomposeResult::joint_weights)
      .def_readonly("transforms", &PyDecomposeResult::transforms)
      .def_readonly("bone_rest", &PyDecomposeResult::bone_rest)
      .def_readonly("parents", &PyDecomposeResult::parents)
      .def_readonly("skeleton", &PyDecomposeResult::skeleton)
      .def_readonly("poses", &PyDecomposeResult::poses)
      .def_readonly("report", &PyDecomposeResult::report)
      .def("__repr__", [](const PyDecomposeResult& r) {
        char buf[192];
        std::snprintf(buf, sizeof buf, "DecomposeResult(%zd bones, %zd frames, rmse=%.4g)",
                      py::array(r.bone_rest).shape(0), py::array(r.transforms).shape(0), r.report.rmse);
        return std::string(buf);
      });

  const std::string doc = R"doc(
Skinning decomposition (decompose.h, the SSDR family): bones, skinning weights and per-frame rigid
bone transforms from a mesh sequence alone; with hierarchy=True also a joint tree, a Skeleton and
per-frame Poses fitted with the tree as a constraint. Releases the GIL.

decompose(rest, frames, *, triangles=None, progress=None, **options) -> DecomposeResult

Args:
    rest: (V, 3) rest (bind-time) model-space vertices, metres.
    frames: (F, V, 3) posed model-space vertices, metres (or a list of F (V, 3) arrays).
    triangles: (T, 3) int vertex indices, or None: the neighbourhoods (mesh 1-rings; without
        triangles the nearest rest neighbours) and the edges smoothness acts on.
    progress: progress(DecomposeProgress) after every iteration; returning False stops (the result so
        far is returned, report.stopped is True).

Keyword options (defaults from the C++ DecomposeOptions; rigsolve.default_options('decompose')):
)doc" + DecomposeTable().Doc(DecomposeOptions{}) +
                          R"doc(    triangles ((T, 3) int array; default None): see above
    progress (callable; default None): see above

Returns:
    A DecomposeResult: joint_indices, joint_weights (V, k), transforms (F, B, 4, 4), bone_rest
    (B, 4, 4), parents (B,), skeleton, F poses (a tree with hierarchy, else a forest of free bones)
    and the report.

Raises:
    ValueError: bad shapes, NaN/Inf, invalid options (num_bones must be given: 1 .. V) with the C++
        message. TypeError: an unknown keyword or a value of the wrong type.
    KeyboardInterrupt: Ctrl-C during the decomposition (it stops after the current iteration); an
        exception raised by the callback is re-raised the same way.
)doc";
  m.def("decompose", &DecomposePy, py::arg("rest"), py::arg("frames"), py::kw_only(),
        py::arg("triangles") = py::none(), py::arg("progress") = py::none(), doc.c_str());
}

}  // namespace rigsolve::python
