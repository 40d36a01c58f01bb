// fitting/: pose fitting (pose_fit.h) to observed meshes or markers: PoseFitter, Marker, the progress
// record and the report.
//
// The C++ fitter points into its character (skeleton, rest mesh, weights) and rig; PyPoseFitter owns
// copies of the mesh and weights at fixed addresses and shares the skeleton and rig. The progress
// callback is installed once at creation as a trampoline to the PythonCallback of the fit in progress,
// so that every fit checks Ctrl-C (and calls the Python callable, if any) after each iteration.
//
// Weight fitting and decomposition bind in their own files in the same way (an OptionTable for the
// scalar options, a fitter class owning its inputs, a trampoline for progress).
#include <pybind11/stl.h>

#include <cstdio>
#include <mutex>
#include <optional>
#include <thread>

#include "callbacks.h"
#include "common.h"
#include "options.h"
#include "rigsolve/fitting/pose_fit.h"
#include "types.h"

namespace rigsolve::python {
namespace {

std::string LossName(const RobustLoss& loss) {
  if (loss.type == RobustLoss::kNone) return "none";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%s:%.17g", RobustLossName(loss.type), loss.scale);
  return buf;
}

const OptionTable<PoseFitOptions>& FitTable() {
  using O = PoseFitOptions;
  static const OptionTable<O> t =
      OptionTable<O>()
          .AddEnum("method", &O::method, {{"lbs", SkinningMethod::kLbs}, {"dqs", SkinningMethod::kDqs}},
                   "the skinning the observations are explained by")
          .AddCustom(
              "loss", "str: 'none' or 'NAME:SCALE', NAME huber, cauchy, soft_l1, arctan or tukey (SCALE in metres)",
              [](O& o, py::handle v) {
                if (!py::isinstance<py::str>(v)) throw py::type_error("loss: expected a str such as 'huber:0.01'");
                o.loss = ValueOrThrow(ParseRobustLoss(v.cast<std::string>()));
              },
              [](const O& o) -> py::object { return py::str(LossName(o.loss)); }, "robust loss on each observation")
          .AddEnum("backend", &O::backend, {{"builtin", FitBackend::kBuiltin}, {"ceres", FitBackend::kCeres}},
                   "the solver: 'builtin' (rigsolve's Levenberg-Marquardt, faster) or 'ceres' (a ceres::Problem)")
          .Add("fit_translations", &O::fit_translations, "a local translation per free joint (metres)")
          .Add("fit_scale", &O::fit_scale, "a uniform scale per free joint")
          .Add("nan_is_missing", &O::nan_is_missing, "mesh fits: NaN rows of a frame are missing observations")
          .Add("rest_weight", &O::rest_weight, ">= 0: pull towards the rest parameters")
          .Add("smoothness_weight", &O::smoothness_weight, ">= 0: pull towards the neighbouring frames")
          .Add("window", &O::window, ">= 1 frames solved jointly")
          .Add("max_iterations", &O::max_iterations, ">= 1, per window")
          .Add("function_tolerance", &O::function_tolerance, "stop when |d cost| <= tolerance * cost")
          .Add("gradient_tolerance", &O::gradient_tolerance, "stop when max |projected gradient| <= tolerance")
          .Add("parameter_tolerance", &O::parameter_tolerance, "stop when |dx| <= tolerance * (|x| + tolerance)")
          .Add("initial_trust_region_radius", &O::initial_trust_region_radius, "> 0, a cold start's first damping^-1")
          .Add("warm_start_trust_region_radius", &O::warm_start_trust_region_radius, "> 0, a warm start's")
          .AddCustom(
              "threads", "int: >= 1, or 0 for every core",
              [](O& o, py::handle v) {
                if (py::isinstance<py::bool_>(v) || !PyIndex_Check(v.ptr())) {
                  throw py::type_error("threads: expected int, got " +
                                       TypeNameOf(v));
                }
                const int n = py::reinterpret_steal<py::int_>(PyNumber_Index(v.ptr())).cast<int>();
                o.threads = n == 0 ? static_cast<int>(std::max(1u, std::thread::hardware_concurrency())) : n;
              },
              [](const O& o) -> py::object { return py::int_(o.threads); },
              "evaluation threads (results are identical for every count)");
  return t;
}

// The character and everything else the C++ fitter points into, at fixed addresses.
struct FitData {
  std::shared_ptr<Skeleton> skeleton;
  Points3d rest;
  SkinWeights weights;
  std::vector<MorphTarget> morph_targets;  // the character's morph (position displacements only)
  std::vector<double> morph_weights;
  std::shared_ptr<PyIkRig> rig;
  std::vector<Marker> markers;
  PythonCallback* active = nullptr;  // the fit in progress' callback (set with the GIL held)
};

struct PyPoseFitter {
  std::unique_ptr<FitData> data;  // declared first: destroyed after the fitter that points into it
  std::optional<PoseFitter> fitter;
  py::object progress;  // the callable given at creation, or None
  bool markers = false;
  std::mutex mutex;  // one fit at a time (the GIL is released inside)
};

// A Marker as Python holds it: the joint may be given by name, resolved against the skeleton.
struct PyMarker {
  Marker marker;
  py::object joint;  // index or name (kJoint)
};

std::unique_ptr<FitData> CharacterData(std::shared_ptr<Skeleton> skeleton, const py::object& rest,
                                       const py::object& joint_indices, const py::object& joint_weights) {
  if (!skeleton) throw py::type_error("skeleton: expected a rigsolve.Skeleton, got None");
  auto d = std::make_unique<FitData>();
  d->skeleton = std::move(skeleton);
  CArrayD r = Float64Array(rest, "rest", {-1, 3}, "(V, 3)");
  const py::ssize_t v = r.shape(0);
  d->rest = Eigen::Map<const Points3d>(r.data(), v, 3);
  auto ji = CanonJointIndices(joint_indices).cast<py::array_t<uint16_t, py::array::c_style>>();
  auto jw = CanonJointWeights(joint_weights).cast<py::array_t<float, py::array::c_style>>();
  CheckShape(ji, "joint_indices", {v, -1}, "(V, k)");
  CheckShape(jw, "joint_weights", {v, ji.shape(1)}, "(V, k) like joint_indices");
  d->weights.influences = static_cast<int>(ji.shape(1));
  d->weights.joints.assign(ji.data(), ji.data() + ji.size());
  d->weights.weights.assign(jw.data(), jw.data() + jw.size());
  return d;
}

std::unique_ptr<PyPoseFitter> MakeFitter(std::shared_ptr<Skeleton> skeleton, const py::object& rest,
                                         const py::object& joint_indices, const py::object& joint_weights,
                                         const py::object* markers, py::kwargs kw) {
  auto f = std::make_unique<PyPoseFitter>();
  f->data = CharacterData(std::move(skeleton), rest, joint_indices, joint_weights);
  FitData* d = f->data.get();
  PoseFitOptions options;
  // The options that are not plain values.
  auto take = [&](const char* key) -> py::object {
    if (!kw.contains(key)) return py::none();
    py::object v = kw[key];
    PyDict_DelItemString(kw.ptr(), key);
    return v;
  };
  py::object rig = take("rig"), confidence = take("confidence");
  py::object morph_positions = take("morph_positions"), morph_weights = take("morph_weights");
  if (morph_positions.is_none() != morph_weights.is_none()) {
    throw py::value_error("morph_positions and morph_weights must be given together");
  }
  if (!morph_positions.is_none()) {
    const py::ssize_t v = d->rest.rows();
    CArrayD mp = Float64Array(morph_positions, "morph_positions", {-1, v, 3}, "(T, V, 3) with V from rest");
    CArrayD mw = Float64Array(morph_weights, "morph_weights", {mp.shape(0)}, "(T,) with T from morph_positions");
    d->morph_targets.resize(static_cast<size_t>(mp.shape(0)));
    for (py::ssize_t t = 0; t < mp.shape(0); ++t) {
      d->morph_targets[t].positions = Eigen::Map<const Points3d>(mp.data() + t * v * 3, v, 3);
    }
    d->morph_weights.assign(mw.data(), mw.data() + mw.size());
  }
  f->progress = take("progress");
  FitTable().Apply(kw, &options, markers ? "PoseFitter.for_markers" : "PoseFitter");
  if (!rig.is_none()) {
    if (!py::isinstance<PyIkRig>(rig)) throw py::type_error("rig: expected a rigsolve.IkRig or None");
    d->rig = rig.cast<std::shared_ptr<PyIkRig>>();
    options.rig = &d->rig->rig;
  }
  if (!confidence.is_none()) {
    CArrayD c = Float64Array(confidence, "confidence", {-1}, "(V,) or (M,)");
    options.confidence.assign(c.data(), c.data() + c.size());
  }
  if (!f->progress.is_none() && !PyCallable_Check(f->progress.ptr())) {
    throw py::type_error("progress: expected a callable or None");
  }
  options.progress = [d](const PoseFitProgress& p) { return d->active ? (*d->active)(p) : true; };
  const FitCharacter character{d->skeleton.get(), &d->rest, &d->weights, d->morph_targets, d->morph_weights};
  if (markers) {
    size_t i = 0;
    for (py::handle h : *markers) {
      const std::string where = "markers[" + std::to_string(i++) + "]";
      if (!py::isinstance<PyMarker>(h)) {
        throw py::type_error(where + ": expected a rigsolve.Marker, got " +
                             TypeNameOf(h));
      }
      const PyMarker& pm = h.cast<const PyMarker&>();
      Marker mk = pm.marker;
      if (mk.kind == Marker::kJoint) mk.joint = JointIndex(*d->skeleton, pm.joint, where + ".joint");
      d->markers.push_back(std::move(mk));
    }
    f->fitter.emplace(ValueOrThrow(PoseFitter::CreateForMarkers(character, d->markers, options)));
  } else {
    f->fitter.emplace(ValueOrThrow(PoseFitter::CreateForMesh(character, options)));
  }
  f->markers = markers != nullptr;
  return f;
}

std::vector<Points3d> FramesToCpp(const py::object& frames, py::ssize_t rows, const char* text) {
  std::vector<Points3d> out;
  auto add = [&](py::handle frame, const std::string& name) {
    CArrayD a = Float64Array(frame, name, {rows, 3}, text);
    out.emplace_back(Eigen::Map<const Points3d>(a.data(), rows, 3));
  };
  if (py::isinstance<py::array>(frames)) {
    py::array a = py::reinterpret_borrow<py::array>(frames);
    RequireReal(a, "frames");
    if (a.ndim() == 2) throw py::value_error("frames: expected (F, " + std::string(text + 1) + " or a list of " + text +
                                             " arrays, got one frame " + ShapeString(a) + " (wrap it in a list)");
    CArrayD all = Float64Array(a, "frames", {-1, rows, 3}, text[1] == 'V' ? "(F, V, 3)" : "(F, M, 3)");
    for (py::ssize_t f = 0; f < all.shape(0); ++f) {
      out.emplace_back(Eigen::Map<const Points3d>(all.data() + f * rows * 3, rows, 3));
    }
    return out;
  }
  if (py::isinstance<py::str>(frames)) throw py::type_error("frames: expected an array or a list of arrays");
  size_t i = 0;
  for (py::handle h : frames) add(h, "frames[" + std::to_string(i++) + "]");
  return out;
}

py::tuple Fit(PyPoseFitter& f, const py::object& frames, const py::object& poses_in, const py::object& progress) {
  const py::ssize_t rows = f.fitter->num_observations();
  const std::vector<Points3d> cpp_frames = FramesToCpp(frames, rows, f.markers ? "(M, 3)" : "(V, 3)");
  std::vector<Pose> poses;
  if (!poses_in.is_none()) {
    size_t i = 0;
    for (py::handle h : poses_in) {
      const std::string where = "poses[" + std::to_string(i++) + "]";
      if (!py::isinstance<PyPose>(h)) throw py::type_error(where + ": expected a rigsolve.Pose");
      Pose p;
      p.local = PoseToCpp(h.cast<const PyPose&>(), f.data->skeleton->num_joints(), where);
      poses.push_back(std::move(p));
    }
  }
  py::object fn = progress.is(py::ellipsis()) ? f.progress : progress;
  if (!fn.is_none() && !PyCallable_Check(fn.ptr())) throw py::type_error("progress: expected a callable or None");
  PythonCallback callback(fn);
  PoseFitReport report;
  Status status;
  {
    py::gil_scoped_release release;
    std::lock_guard<std::mutex> lock(f.mutex);
    f.data->active = &callback;
    status = f.fitter->Fit(cpp_frames, &poses, &report);
    f.data->active = nullptr;
  }
  callback.RethrowIfFailed();  // the callback's exception, or KeyboardInterrupt after Ctrl-C
  ThrowIfError(status);
  py::list out;
  for (const Pose& p : poses) out.append(py::cast(PoseFromCpp(p)));
  return py::make_tuple(out, report);
}

template <typename Get>
py::array PerFrame(const PoseFitReport& r, Get get) {
  using T = decltype(get(r.frames[0]));
  py::array_t<T> a({static_cast<py::ssize_t>(r.frames.size())});
  for (size_t i = 0; i < r.frames.size(); ++i) a.mutable_data()[i] = get(r.frames[i]);
  return a;
}

}  // namespace

void BindPoseFit(py::module_& m) {
  AddDefaultOptions("pose_fit", [] {
    py::dict d = FitTable().ToDict(PoseFitOptions{});
    d["confidence"] = py::none();
    d["rig"] = py::none();
    d["progress"] = py::none();
    d["morph_positions"] = py::none();
    d["morph_weights"] = py::none();
    return d;
  });

  py::class_<PyMarker>(m, "Marker", R"doc(
A motion-capture marker for PoseFitter.for_markers: a point attached to a joint (Marker.on_joint) or
to the skin (Marker.on_surface), moving with it. Immutable.
)doc")
      .def_static(
          "on_joint",
          [](const std::string& name, const py::object& joint, const py::object& offset) {
            PyMarker m;
            m.marker.name = name;
            m.marker.kind = Marker::kJoint;
            m.marker.offset = Vector3(offset, "offset");
            if (!py::isinstance<py::str>(joint) && (py::isinstance<py::bool_>(joint) || !PyIndex_Check(joint.ptr()))) {
              throw py::type_error("joint: expected a joint index (int) or name (str)");
            }
            m.joint = joint;
            return m;
          },
          py::arg("name"), py::arg("joint"), py::arg("offset") = py::make_tuple(0.0, 0.0, 0.0),
          "A marker on a joint (index or name) at a (3,) offset in the joint's frame, metres.")
      .def_static(
          "on_surface",
          [](const std::string& name, const std::vector<int>& vertices, const py::object& barycentric) {
            if (vertices.empty() || vertices.size() > 3) {
              throw py::value_error("vertices: expected 1 to 3 vertex indices, got " + std::to_string(vertices.size()));
            }
            PyMarker m;
            m.marker.name = name;
            m.marker.kind = Marker::kSurface;
            for (size_t i = 0; i < vertices.size(); ++i) m.marker.vertices[i] = vertices[i];
            if (barycentric.is_none()) {
              for (size_t i = 0; i < 3; ++i) m.marker.barycentric[i] = i < vertices.size() ? 1.0 / vertices.size() : 0.0;
            } else {
              CArrayD b = Float64Array(barycentric, "barycentric", {static_cast<py::ssize_t>(vertices.size())}, "(n,)");
              for (size_t i = 0; i < 3; ++i) m.marker.barycentric[i] = i < vertices.size() ? b.data()[i] : 0.0;
            }
            m.joint = py::none();
            return m;
          },
          py::arg("name"), py::arg("vertices"), py::arg("barycentric") = py::none(),
          "A marker on the skin: a barycentric point of 1 to 3 rest-mesh vertices (weights summing to one; default\n"
          "equal).")
      .def_property_readonly("name", [](const PyMarker& m) { return m.marker.name; })
      .def_property_readonly("kind", [](const PyMarker& m) { return m.marker.kind == Marker::kJoint ? "joint" : "surface"; },
                             "'joint' or 'surface'.")
      .def_property_readonly("joint", [](const PyMarker& m) { return m.joint; }, "The joint (index or name), or None.")
      .def_property_readonly("offset", [](const PyMarker& m) { return Vector3ToArray(m.marker.offset); },
                             "(3,) in the joint's frame, metres.")
      .def_property_readonly(
          "vertices",
          [](const PyMarker& m) {
            std::vector<int> v;
            for (int i : m.marker.vertices) {
              if (i >= 0) v.push_back(i);
            }
            return v;
          },
          "Vertex indices of a surface marker.")
      .def("__repr__", [](const PyMarker& m) {
        return "Marker('" + m.marker.name + "', " + (m.marker.kind == Marker::kJoint ? "joint" : "surface") + ")";
      });

  py::class_<PoseFitProgress>(m, "PoseFitProgress",
                              "What the progress callback of PoseFitter.fit receives after every iteration.")
      .def_readonly("frame", &PoseFitProgress::frame, "The frame being fitted (the last of its window).")
      .def_readonly("frames_done", &PoseFitProgress::frames_done, "Frames finished before this one.")
      .def_readonly("num_frames", &PoseFitProgress::num_frames)
      .def_readonly("iteration", &PoseFitProgress::iteration, "Within the current window.")
      .def_readonly("cost", &PoseFitProgress::cost)
      .def("__repr__", [](const PoseFitProgress& p) {
        char buf[128];
        std::snprintf(buf, sizeof buf, "PoseFitProgress(frame=%d/%d, iteration=%d, cost=%.4g)", p.frame, p.num_frames,
                      p.iteration, p.cost);
        return std::string(buf);
      });

  py::class_<PoseFitFrameReport>(m, "PoseFitFrameReport", R"doc(
One frame of a PoseFitReport. status: 'converged', 'budget_exhausted', 'stopped' or 'failed';
observed: observations used; rmse, max_error: metres over the observed, unweighted; rmse_relative,
max_error_relative: divided by the rest mesh's bounding-box diagonal; initial_rmse: before fitting;
cost: final data cost; iterations: of its window; time_ms: its window's, per frame; on the ceres
backend ceres_termination and ceres_report (Ceres' BriefReport) of its window.
)doc")
      .def_property_readonly("status", [](const PoseFitFrameReport& f) { return std::string(PoseFitStatusName(f.status)); })
      .def_readonly("observed", &PoseFitFrameReport::observed)
      .def_readonly("rmse", &PoseFitFrameReport::rmse)
      .def_readonly("max_error", &PoseFitFrameReport::max_error)
      .def_readonly("rmse_relative", &PoseFitFrameReport::rmse_relative)
      .def_readonly("max_error_relative", &PoseFitFrameReport::max_error_relative)
      .def_readonly("initial_rmse", &PoseFitFrameReport::initial_rmse)
      .def_readonly("cost", &PoseFitFrameReport::cost)
      .def_readonly("iterations", &PoseFitFrameReport::iterations)
      .def_readonly("time_ms", &PoseFitFrameReport::time_ms)
      .def_readonly("ceres_termination", &PoseFitFrameReport::ceres_termination,
                    "Ceres' termination type of its window ('CONVERGENCE', ...); '' on the builtin backend")
      .def_readonly("ceres_report", &PoseFitFrameReport::ceres_report,
                    "Ceres' Solver::Summary::BriefReport() of its window; '' on the builtin backend")
      .def("__repr__", [](const PoseFitFrameReport& f) {
        char buf[128];
        std::snprintf(buf, sizeof buf, "PoseFitFrameReport('%s', rmse=%.3g, iterations=%d)", PoseFitStatusName(f.status),
                      f.rmse, f.iterations);
        return std::string(buf);
      });

  py::class_<PoseFitReport>(m, "PoseFitReport", R"doc(
What PoseFitter.fit achieved. Per frame: frames (list[PoseFitFrameReport]) and the same figures as
(F,) arrays: frame_status (list[str]), rmse, max_error (metres), rmse_relative, max_error_relative
(of the rest mesh's bounding-box diagonal), initial_rmse, iterations (int32), frame_time_ms. Overall:
status (the worst frame's; 'stopped' when the callback stopped the fit), message, time_ms, diagonal
(metres), max_rmse_relative, backend ('builtin' or 'ceres').
)doc")
      .def_readonly("frames", &PoseFitReport::frames)
      .def_property_readonly("status", [](const PoseFitReport& r) { return std::string(PoseFitStatusName(r.status)); })
      .def_readonly("message", &PoseFitReport::message)
      .def_readonly("time_ms", &PoseFitReport::time_ms)
      .def_readonly("diagonal", &PoseFitReport::diagonal)
      .def_property_readonly("backend", [](const PoseFitReport& r) { return std::string(FitBackendName(r.backend)); },
                             "the solver that ran: 'builtin' or 'ceres'")
      .def_property_readonly("max_rmse_relative", &PoseFitReport::max_rmse_relative)
      .def_property_readonly("frame_status",
                             [](const PoseFitReport& r) {
                               std::vector<std::string> s;
                               for (const auto& f : r.frames) s.push_back(PoseFitStatusName(f.status));
                               return s;
                             })
      .def_property_readonly("rmse", [](const PoseFitReport& r) { return PerFrame(r, [](auto& f) { return f.rmse; }); },
                             "(F,) float64 metres.")
      .def_property_readonly("max_error",
                             [](const PoseFitReport& r) { return PerFrame(r, [](auto& f) { return f.max_error; }); },
                             "(F,) float64 metres.")
      .def_property_readonly("rmse_relative",
                             [](const PoseFitReport& r) { return PerFrame(r, [](auto& f) { return f.rmse_relative; }); },
                             "(F,) float64.")
      .def_property_readonly(
          "max_error_relative",
          [](const PoseFitReport& r) { return PerFrame(r, [](auto& f) { return f.max_error_relative; }); }, "(F,) float64.")
      .def_property_readonly("initial_rmse",
                             [](const PoseFitReport& r) { return PerFrame(r, [](auto& f) { return f.initial_rmse; }); },
                             "(F,) float64 metres.")
      .def_property_readonly("iterations",
                             [](const PoseFitReport& r) { return PerFrame(r, [](auto& f) { return f.iterations; }); },
                             "(F,) int32.")
      .def_property_readonly("frame_time_ms",
                             [](const PoseFitReport& r) { return PerFrame(r, [](auto& f) { return f.time_ms; }); },
                             "(F,) float64 milliseconds.")
      .def("__repr__", [](const PoseFitReport& r) {
        char buf[160];
        std::snprintf(buf, sizeof buf, "PoseFitReport('%s', %zu frames, max_rmse_relative=%.3g, time_ms=%.1f)",
                      PoseFitStatusName(r.status), r.frames.size(), r.max_rmse_relative(), r.time_ms);
        return std::string(buf);
      });

  const std::string options_doc = FitTable().Doc(PoseFitOptions{}) +
                                  "    confidence ((V,) or (M,) array; default None): per observation >= 0 (0: ignored)\n"
                                  "    rig (IkRig; default None): joint models and limits (built on `skeleton`); None: "
                                  "every weighted joint a ball joint, their common ancestor translating\n"
                                  "    progress (callable; default None): progress(PoseFitProgress) after every "
                                  "iteration; returning False stops the fit (status 'stopped')\n"
                                  "    morph_positions ((T, V, 3) array; default None), morph_weights ((T,) array): "
                                  "morph targets over rest and their weights (SkinnedMeshSet.morph_positions / "
                                  "morph_weights): the model skins rest + sum_t w_t morph_positions[t]; the weights are "
                                  "given, not fitted\n";
  const std::string fitter_doc = R"doc(
Skeleton poses from observed deformed meshes (PoseFitter(...)) or markers (PoseFitter.for_markers),
through LBS or DQS, by Levenberg-Marquardt over the rig's parameters (pose_fit.h).

PoseFitter(skeleton, rest, joint_indices, joint_weights, **options)

Args:
    skeleton: the character's Skeleton.
    rest: (V, 3) bind-time model-space vertices, metres.
    joint_indices, joint_weights: (V, k) skin influences (rows are normalised by the fitter).

Keyword options (defaults from the C++ PoseFitOptions; rigsolve.default_options('pose_fit')):
)doc" + options_doc + R"doc(
Raises:
    ValueError: invalid options, counts that disagree, NaN/Inf, a rig built on another skeleton (the
        C++ message). TypeError: an unknown keyword or a value of the wrong type.
)doc";
  py::class_<PyPoseFitter>(m, "PoseFitter", fitter_doc.c_str())
      .def(py::init([](std::shared_ptr<Skeleton> s, const py::object& rest, const py::object& ji, const py::object& jw,
                       py::kwargs kw) { return MakeFitter(std::move(s), rest, ji, jw, nullptr, std::move(kw)); }),
           py::arg("skeleton"), py::arg("rest"), py::arg("joint_indices"), py::arg("joint_weights"))
      .def_static(
          "for_markers",
          [](std::shared_ptr<Skeleton> s, const py::object& rest, const py::object& ji, const py::object& jw,
             const py::object& markers, py::kwargs kw) {
            return MakeFitter(std::move(s), rest, ji, jw, &markers, std::move(kw));
          },
          py::arg("skeleton"), py::arg("rest"), py::arg("joint_indices"), py::arg("joint_weights"), py::arg("markers"),
          "A fitter whose observations are M markers (a list of rigsolve.Marker): frames are (M, 3), a NaN row is a\n"
          "missing marker. Same keyword options as PoseFitter(); ValueError also for a marker whose joint or\n"
          "vertices are out of range or whose barycentric weights do not sum to one.")
      .def("fit", &Fit, py::arg("frames"), py::arg("poses") = py::none(), py::kw_only(),
           py::arg("progress") = py::ellipsis(), R"doc(
Fits every frame, releasing the GIL.

Args:
    frames: (F, V, 3) (markers: (F, M, 3)) observed model-space positions, metres, or a list of (V, 3)
        arrays. NaN rows are missing observations where nan_is_missing (always for markers).
    poses: None (start at rest) or F Poses: the first window starts from poses[0]; joints outside the
        problem keep these poses' values.
    progress: overrides the fitter's progress callable for this fit (None: none).

Returns:
    (poses, report): a list of F new Poses (local TRS; quaternions x, y, z, w) and a PoseFitReport.
    A stop by the callback returns normally with report.status == 'stopped'.

Raises:
    ValueError: a frame of the wrong shape, NaN/Inf that is not a missing row, poses of the wrong count.
    KeyboardInterrupt: Ctrl-C during the fit (it stops after the current iteration); an exception
        raised by the callback is re-raised the same way.
)doc")
      .def_property_readonly("num_observations", [](const PyPoseFitter& f) { return f.fitter->num_observations(); },
                             "V (or M for markers): rows of a frame.")
      .def_property_readonly("num_params", [](const PyPoseFitter& f) { return f.fitter->num_params(); }, "Per frame.")
      .def_property_readonly("diagonal", [](const PyPoseFitter& f) { return f.fitter->diagonal(); },
                             "The rest mesh's bounding-box diagonal, metres.")
      .def_property_readonly("skeleton", [](const PyPoseFitter& f) { return f.data->skeleton; });
}

}  // namespace rigsolve::python
