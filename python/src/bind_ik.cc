// ik/: joint models and rigs (from JSON, dicts or JointModel objects), targets, the report, the
// Levenberg-Marquardt IkSolver, CCD and FABRIK, and the analytic two-bone and aim jobs.
//
// Lifetimes: the C++ IkRig points into its Skeleton and IkSolver into its IkRig; the Python objects hold
// shared pointers along the same chain (IkSolver -> PyIkRig -> Skeleton), so any of them may be dropped
// in any order. Solves copy the pose in, release the GIL, and return a new Pose.
#include <pybind11/stl.h>

#include <mutex>
#include <optional>

#include "common.h"
#include "options.h"
#include "rigsolve/ik/aim.h"
#include "rigsolve/ik/ccd.h"
#include "rigsolve/ik/fabrik.h"
#include "rigsolve/ik/ik_evaluate.h"
#include "rigsolve/ik/ik_rig_json.h"
#include "rigsolve/ik/ik_solver.h"
#include "rigsolve/ik/two_bone.h"
#include "types.h"

namespace rigsolve::python {
namespace {

using namespace pybind11::literals;

// ---- Option tables (defaults are the C++ structs') ---------------------------------------------------

const OptionTable<IkSolverOptions>& SolverTable() {
  using O = IkSolverOptions;
  static const OptionTable<O> t =
      OptionTable<O>()
          .AddEnum("backend", &O::backend,
                   {{IkBackendName(IkBackend::kBuiltin), IkBackend::kBuiltin}, {IkBackendName(IkBackend::kCeres), IkBackend::kCeres}},
                   "'builtin': rigsolve's projected Levenberg-Marquardt (no allocation per solve); 'ceres': Ceres, "
                   "a reused ceres::Problem")
          .AddEnum("start", &O::start,
                   {{IkStartName(IkStart::kPose), IkStart::kPose},
                    {IkStartName(IkStart::kRest), IkStart::kRest},
                    {IkStartName(IkStart::kMidRange), IkStart::kMidRange}},
                   "the first attempt starts from the pose passed in, the rest pose, or the middle of every range")
          .Add("max_iterations", &O::max_iterations, "linear solves per call over every attempt, >= 1")
          .Add("max_time_us", &O::max_time_us, "wall-time budget per call in microseconds; 0: none")
          .Add("max_restarts", &O::max_restarts, "seeded random restarts, >= 0")
          .Add("max_iterations_per_attempt", &O::max_iterations_per_attempt, "ends an attempt while restarts remain, >= 1")
          .Add("seed", &O::seed, "random restarts' seed (a solve is deterministic for a seed)")
          .Add("align_root", &O::align_root, "move a translating ball-joint root by Kabsch before cold starts")
          .Add("position_tolerance", &O::position_tolerance, "metres, > 0")
          .Add("orientation_tolerance", &O::orientation_tolerance, "radians, > 0")
          .Add("rest_weight", &O::rest_weight, "regularisation towards the rest parameters (plus stiffness), >= 0")
          .Add("previous_weight", &O::previous_weight, "regularisation towards the pose passed in, >= 0")
          .Add("polish", &O::polish, "continue without regularisation after a stall outside tolerance")
          .Add("limit_avoidance_rate", &O::limit_avoidance_rate, "in [0, 1]; 0 turns limit avoidance off")
          .Add("limit_avoidance_margin", &O::limit_avoidance_margin, "in (0, 1]: outer fraction of a half-range")
          .Add("null_space_avoidance", &O::null_space_avoidance, ">= 0 gain of the warm start's null-space step off the limits (0: off)")
          .Add("null_space_avoidance_step", &O::null_space_avoidance_step, "> 0, the largest such step per parameter and frame")
          .Add("max_joint_step", &O::max_joint_step, ">= 0 radians a warm-started frame may move a joint (0: no cap)")
          .Add("initial_trust_region_radius", &O::initial_trust_region_radius, "> 0, rest / mid-range / restarts")
          .Add("warm_start_trust_region_radius", &O::warm_start_trust_region_radius, "> 0, first attempt from a pose")
          .Add("min_relative_decrease", &O::min_relative_decrease, "in [0, 1): step acceptance ratio")
          .Add("function_tolerance", &O::function_tolerance, ">= 0: stall on a small relative cost change")
          .Add("gradient_tolerance", &O::gradient_tolerance, ">= 0: stall on a small projected gradient")
          .Add("parameter_tolerance", &O::parameter_tolerance, ">= 0: stall on a small step")
          .Add("stall_iterations", &O::stall_iterations, ">= 1: iterations between progress checks")
          .Add("stall_relative_decrease", &O::stall_relative_decrease, "in [0, 1): progress needed per check");
  return t;
}

const OptionTable<CcdOptions>& CcdTable() {
  using O = CcdOptions;
  static const OptionTable<O> t =
      OptionTable<O>()
          .Add("max_iterations", &O::max_iterations, "sweeps, >= 0")
          .Add("max_time_us", &O::max_time_us, "wall-time budget in microseconds; 0: none")
          .Add("position_tolerance", &O::position_tolerance, "metres, > 0")
          .Add("orientation_tolerance", &O::orientation_tolerance, "radians, > 0")
          .Add("stall_iterations", &O::stall_iterations, ">= 1: sweeps without progress before giving up")
          .Add("min_relative_improvement", &O::min_relative_improvement, "in [0, 1): what counts as progress")
          .Add("max_step_angle", &O::max_step_angle, "radians, > 0: a joint turns at most this per sweep");
  return t;
}

const OptionTable<FabrikOptions>& FabrikTable() {
  using O = FabrikOptions;
  static const OptionTable<O> t =
      OptionTable<O>()
          .Add("max_iterations", &O::max_iterations, "iterations (every chain once each), >= 0")
          .Add("max_time_us", &O::max_time_us, "wall-time budget in microseconds; 0: none")
          .Add("position_tolerance", &O::position_tolerance, "metres, > 0")
          .Add("orientation_tolerance", &O::orientation_tolerance, "radians, > 0 (unused by position targets)")
          .Add("stall_iterations", &O::stall_iterations, ">= 1: iterations without progress before giving up")
          .Add("min_relative_improvement", &O::min_relative_improvement, "in [0, 1): what counts as progress")
          .Add("chain_root", &O::chain_root, "skeleton joint index, or -1: automatic");
  return t;
}

// ---- Joint models and rigs -------------------------------------------------------------------------------

JointModel WithStiffness(JointModel m, double stiffness) {
  m.stiffness = stiffness;
  return m;
}

std::shared_ptr<PyIkRig> RigFromDesc(std::shared_ptr<Skeleton> skeleton, IkRigDesc desc) {
  auto r = std::make_shared<PyIkRig>();
  r->skeleton = std::move(skeleton);
  r->rig = ValueOrThrow(IkRig::Build(*r->skeleton, std::move(desc)));
  return r;
}

std::shared_ptr<PyIkRig> RigFromJson(std::shared_ptr<Skeleton> skeleton, const std::string& text) {
  auto r = std::make_shared<PyIkRig>();
  r->skeleton = std::move(skeleton);
  r->rig = ValueOrThrow(IkRigFromJson(*r->skeleton, text));
  return r;
}

std::shared_ptr<PyIkRig> BuildRig(std::shared_ptr<Skeleton> skeleton, const py::object& joints,
                                  const py::object& effectors, bool root_translates, const py::object& translation_joint) {
  if (!skeleton) throw py::type_error("skeleton: expected a rigsolve.Skeleton, got None");
  IkRigDesc desc = IkRigDesc::AllLocked(*skeleton);
  if (!joints.is_none()) {
    if (!py::isinstance<py::dict>(joints)) {
      throw py::type_error("joints: expected a dict {joint name or index: JointModel}");
    }
    for (auto item : py::reinterpret_borrow<py::dict>(joints)) {
      const std::string where = "joints[" + py::repr(item.first).cast<std::string>() + "]";
      const int j = JointIndex(*skeleton, item.first, where);
      if (!py::isinstance<JointModel>(item.second)) {
        throw py::type_error(where + ": expected a rigsolve.JointModel, got " +
                             TypeNameOf(item.second));
      }
      desc.joints[j] = item.second.cast<JointModel>();
    }
  }
  if (!effectors.is_none()) {
    size_t i = 0;
    for (py::handle e : effectors) {
      const std::string where = "effectors[" + std::to_string(i++) + "]";
      if (!py::isinstance<py::tuple>(e) && !py::isinstance<py::list>(e)) {
        throw py::type_error(where + ": expected a tuple (name, joint) or (name, joint, offset)");
      }
      py::sequence s = py::reinterpret_borrow<py::sequence>(e);
      if (s.size() != 2 && s.size() != 3) {
        throw py::value_error(where + ": expected (name, joint) or (name, joint, offset), got " +
                              std::to_string(s.size()) + " items");
      }
      Effector eff;
      eff.name = py::str(s[0]).cast<std::string>();
      eff.joint = JointIndex(*skeleton, s[1], where + ".joint");
      if (s.size() == 3) eff.offset = Vector3(s[2], where + ".offset");
      desc.effectors.push_back(std::move(eff));
    }
  }
  desc.root_translates = root_translates;
  desc.translation_joint = JointIndex(*skeleton, translation_joint, "translation_joint");
  return RigFromDesc(std::move(skeleton), std::move(desc));
}

std::string JsonFromDict(const py::object& d) {
  // numpy arrays and scalars become lists and numbers; anything else json cannot write is a TypeError.
  py::cpp_function to_list([](py::handle o) -> py::object {
    if (py::hasattr(o, "tolist")) return o.attr("tolist")();
    throw py::type_error("rig description: " + TypeNameOf(o) +
                         " is not JSON serialisable");
  });
  return py::module_::import("json").attr("dumps")(d, "default"_a = to_list).cast<std::string>();
}

py::array Params(const std::vector<double>& x) {
  py::array_t<double> a({static_cast<py::ssize_t>(x.size())});
  std::copy(x.begin(), x.end(), a.mutable_data());
  return a;
}

Pose PoseOrRest(const Skeleton& s, const py::object& pose, const char* name) {
  Pose p;
  if (pose.is_none()) return RestPose(s);
  if (!py::isinstance<PyPose>(pose)) {
    throw py::type_error(std::string(name) + ": expected a rigsolve.Pose or None, got " +
                         TypeNameOf(pose));
  }
  p.local = PoseToCpp(pose.cast<const PyPose&>(), s.num_joints(), name);
  return p;
}

// ---- Targets ---------------------------------------------------------------------------------------------

// A target as Python holds it: the C++ target, and the effector's name when it was given by name
// (resolved against the rig each time the target is used).
struct PyIkTarget {
  IkTarget target;
  std::string effector_name;
};

PyIkTarget MakeTarget(IkTargetType type, const py::object& effector, double weight) {
  PyIkTarget t;
  t.target.type = type;
  t.target.weight = weight;
  if (py::isinstance<py::str>(effector)) {
    t.effector_name = effector.cast<std::string>();
  } else if (!py::isinstance<py::bool_>(effector) && PyIndex_Check(effector.ptr())) {
    t.target.effector = py::reinterpret_steal<py::int_>(PyNumber_Index(effector.ptr())).cast<int>();
  } else {
    throw py::type_error("effector: expected an effector index (int) or name (str), got " +
                         TypeNameOf(effector));
  }
  return t;
}

std::vector<IkTarget> TargetsToCpp(const IkRig& rig, const py::object& targets) {
  if (py::isinstance<PyIkTarget>(targets)) throw py::type_error("targets: expected a list of rigsolve.IkTarget");
  std::vector<IkTarget> out;
  size_t i = 0;
  for (py::handle h : targets) {
    const std::string where = "targets[" + std::to_string(i++) + "]";
    if (!py::isinstance<PyIkTarget>(h)) {
      throw py::type_error(where + ": expected a rigsolve.IkTarget, got " +
                           TypeNameOf(h));
    }
    const PyIkTarget& t = h.cast<const PyIkTarget&>();
    IkTarget c = t.target;
    if (!t.effector_name.empty()) {
      c.effector = rig.FindEffector(t.effector_name);
      if (c.effector < 0) throw py::value_error(where + ": no effector named '" + t.effector_name + "' in the rig");
    }
    out.push_back(c);
  }
  return out;
}

std::string TargetRepr(const PyIkTarget& t) {
  const std::string e = t.effector_name.empty() ? std::to_string(t.target.effector) : "'" + t.effector_name + "'";
  char w[32];
  std::snprintf(w, sizeof w, "%g", t.target.weight);
  return std::string("IkTarget(") + IkTargetTypeName(t.target.type) + ", effector=" + e + ", weight=" + w + ")";
}

// ---- Solves ----------------------------------------------------------------------------------------------

// invalid_input is a ValueError with the solver's message (the pose is untouched); every other status
// is the caller's to read in the report.
void ThrowIfInvalid(const IkReport& r) {
  if (r.status == IkStatus::kInvalidInput) throw py::value_error(r.message);
}

struct PyIkSolver {
  std::shared_ptr<PyIkRig> rig;
  std::optional<IkSolver> solver;
  std::mutex mutex;  // one Solve at a time (the GIL is released inside)
};

// Applies IkSolver keywords; the retired spelling backend="projected_lm" (before "builtin" named the
// built-in solver) is a ValueError that names its replacement.
void ApplySolverOptions(const py::kwargs& kw, IkSolverOptions* options, const char* what) {
  if (kw.contains("backend") && py::isinstance<py::str>(kw["backend"]) && kw["backend"].cast<std::string>() == "projected_lm") {
    throw py::value_error("backend: 'projected_lm' is now 'builtin' (rigsolve's own Levenberg-Marquardt, the default); "
                          "'ceres' runs Ceres");
  }
  SolverTable().Apply(kw, options, what);
}

std::unique_ptr<PyIkSolver> MakeSolver(std::shared_ptr<PyIkRig> rig, const py::object& layout, const py::kwargs& kw) {
  if (!rig) throw py::type_error("rig: expected a rigsolve.IkRig, got None");
  IkSolverOptions options;
  ApplySolverOptions(kw, &options, "IkSolver");
  const std::vector<IkTarget> targets = TargetsToCpp(rig->rig, layout);
  auto s = std::make_unique<PyIkSolver>();
  s->solver.emplace(ValueOrThrow(IkSolver::Create(rig->rig, targets, options)));
  s->rig = std::move(rig);
  return s;
}

py::tuple Solve(PyIkSolver& s, const py::object& targets, const py::object& pose_in) {
  const std::vector<IkTarget> t = TargetsToCpp(s.rig->rig, targets);
  Pose pose = PoseOrRest(*s.rig->skeleton, pose_in, "pose");
  IkReport report;
  {
    py::gil_scoped_release release;
    std::lock_guard<std::mutex> lock(s.mutex);
    s.solver->Solve(t, &pose, &report);
  }
  ThrowIfInvalid(report);
  return py::make_tuple(PoseFromCpp(pose), report);
}

template <typename Options, typename Run>
py::tuple IterativeSolve(const OptionTable<Options>& table, const char* name, const PyIkRig& rig,
                         const py::object& targets, const py::object& pose_in, const py::kwargs& kw, Run run) {
  Options options;
  table.Apply(kw, &options, name);
  ThrowIfError(options.Validate());
  const std::vector<IkTarget> t = TargetsToCpp(rig.rig, targets);
  Pose pose = PoseOrRest(*rig.skeleton, pose_in, "pose");
  IkReport report;
  {
    py::gil_scoped_release release;
    report = run(rig.rig, t, options, &pose);
  }
  ThrowIfInvalid(report);
  return py::make_tuple(PoseFromCpp(pose), report);
}

std::string OptionsDoc(const char* intro, const std::string& table, const char* outro) {
  return std::string(intro) + table + outro;
}

}  // namespace

void BindIk(py::module_& m) {
  AddDefaultOptions("ik_solver", [] { return SolverTable().ToDict(IkSolverOptions{}); });
  AddDefaultOptions("ccd", [] { return CcdTable().ToDict(CcdOptions{}); });
  AddDefaultOptions("fabrik", [] { return FabrikTable().ToDict(FabrikOptions{}); });

  // ---- JointModel ----
  py::class_<JointModel>(m, "JointModel", R"doc(
How one joint of an IkRig may move, relative to its rest rotation (local = rest_local * delta), with
exact limits. Axes are unit vectors in the joint's rest-local frame; angles are RADIANS here (the JSON
and dict forms of IkRig take degrees). Build with the static constructors: locked(), ball(), hinge(),
swing_twist(), euler(). Immutable.
)doc")
      .def_static("locked", &JointModel::Locked, "A joint that does not move (0 parameters).")
      .def_static(
          "ball", [](double stiffness) { return JointModel::Ball(stiffness); }, py::kw_only(),
          py::arg("stiffness") = JointModel{}.stiffness, "Any rotation (3 parameters: a rotation vector, radians).")
      .def_static(
          "hinge",
          [](const py::object& axis, double lo, double hi, double stiffness) {
            return WithStiffness(JointModel::Hinge(Vector3(axis, "axis"), lo, hi), stiffness);
          },
          py::arg("axis"), py::arg("min_angle"), py::arg("max_angle"), py::kw_only(),
          py::arg("stiffness") = JointModel{}.stiffness,
          "Rotation about a (3,) axis (rest-local frame, any non-zero length) by an angle in [min_angle, max_angle]\n"
          "radians (1 parameter).")
      .def_static(
          "swing_twist",
          [](const py::object& axis, double tmin, double tmax, double sy, double sz, double stiffness) {
            return WithStiffness(JointModel::SwingTwist(Vector3(axis, "axis"), tmin, tmax, sy, sz), stiffness);
          },
          py::arg("axis"), py::arg("twist_min"), py::arg("twist_max"), py::arg("swing_y"), py::arg("swing_z"),
          py::kw_only(), py::arg("stiffness") = JointModel{}.stiffness,
          "Twist about a (3,) axis in [twist_min, twist_max], then a swing of the axis inside an elliptical cone with\n"
          "half-angles swing_y, swing_z in (0, pi) (radians; the swing axes are JointModel::SwingAxes(), see\n"
          "docs/ik-rig.md). 3 parameters.")
      .def_static(
          "euler",
          [](const std::string& order, const py::object& lo, const py::object& hi, double stiffness) {
            return WithStiffness(JointModel::Euler(order, Vector3(lo, "min"), Vector3(hi, "max")), stiffness);
          },
          py::arg("order"), py::arg("min"), py::arg("max"), py::kw_only(), py::arg("stiffness") = JointModel{}.stiffness,
          "R1(a1) R2(a2) R3(a3) about the rest-local coordinate axes named by order ('XYZ', 'ZXY', ...), each angle\n"
          "in its (3,) [min, max] range, radians. 3 parameters.")
      .def_property_readonly("type", [](const JointModel& j) { return std::string(JointTypeName(j.type)); },
                             "'locked', 'hinge', 'euler', 'ball' or 'swing_twist'.")
      .def_property_readonly("axis", [](const JointModel& j) { return Vector3ToArray(j.axis); },
                             "(3,) hinge or twist axis, rest-local frame.")
      .def_property_readonly("min_angle", [](const JointModel& j) { return j.min_angle; }, "Hinge / twist minimum, radians.")
      .def_property_readonly("max_angle", [](const JointModel& j) { return j.max_angle; }, "Hinge / twist maximum, radians.")
      .def_property_readonly("swing_y", [](const JointModel& j) { return j.swing_y; }, "Swing half-angle, radians.")
      .def_property_readonly("swing_z", [](const JointModel& j) { return j.swing_z; }, "Swing half-angle, radians.")
      .def_property_readonly("euler_order", [](const JointModel& j) { return j.euler_order; })
      .def_property_readonly("euler_min", [](const JointModel& j) { return Vector3ToArray(j.euler_min); },
                             "(3,) radians.")
      .def_property_readonly("euler_max", [](const JointModel& j) { return Vector3ToArray(j.euler_max); },
                             "(3,) radians.")
      .def_property_readonly("stiffness", [](const JointModel& j) { return j.stiffness; },
                             "Weight on moving away from rest, added to the solver's rest_weight.")
      .def_property_readonly("num_params", &JointModel::num_params)
      .def("__repr__", [](const JointModel& j) { return std::string("JointModel('") + JointTypeName(j.type) + "')"; });

  // ---- IkRig ----
  py::class_<PyIkRig, std::shared_ptr<PyIkRig>>(m, "IkRig", R"doc(
Which joints of a skeleton an IK solve may move (joint models with exact limits), whether one joint
translates, and the named effectors (points on joints) that targets refer to. Immutable; keeps the
skeleton alive.

Build it from JointModel objects (IkRig(skeleton, joints={...}, effectors=[...])), from the JSON
format of docs/ik-rig.md (IkRig.from_json, IkRig.read) or from a dict with the same schema
(IkRig.from_dict; angles in DEGREES there, radians in JointModel). Joints not listed are locked.

Parameters (params_to_pose, pose_to_params, lower_bounds, upper_bounds) are (P,) float64 in skeleton
order: per free joint its model's parameters (radians), then the root translation (metres).
)doc")
      .def(py::init(&BuildRig), py::arg("skeleton"), py::arg("joints") = py::none(), py::arg("effectors") = py::none(),
           py::kw_only(), py::arg("root_translates") = IkRigDesc{}.root_translates,
           py::arg("translation_joint") = IkRigDesc{}.translation_joint, R"doc(
Args:
    skeleton: the Skeleton the rig moves.
    joints: {joint name or index: JointModel} for the free joints (the others are locked).
    effectors: a list of (name, joint) or (name, joint, offset) tuples: joint a name or index, offset
        (3,) in the joint's frame, metres.
    root_translates: whether translation_joint may translate (in its parent's space).
    translation_joint: name or index of the joint that translates.

Raises:
    ValueError: IkRig::Build's checks (a zero axis, min > max, a swing half-angle outside (0, pi), a
        repeated or empty effector name, nothing free, ...), with the C++ message; an unknown joint name.
)doc")
      .def_static("from_json", &RigFromJson, py::arg("skeleton"), py::arg("text"),
                  "A rig from JSON text in the format of docs/ik-rig.md (angles in degrees). ValueError names the\n"
                  "key path on any error (e.g. 'joints.elbow.max: expected a number, got a string').")
      .def_static(
          "from_dict",
          [](std::shared_ptr<Skeleton> s, const py::object& d) { return RigFromJson(std::move(s), JsonFromDict(d)); },
          py::arg("skeleton"), py::arg("description"),
          "A rig from a dict with the JSON schema of docs/ik-rig.md ({'joints': {name: {'model': 'hinge', 'axis':\n"
          "[0, 0, 1], 'min': 0, 'max': 150}}, 'effectors': [{'name': ..., 'joint': ..., 'offset': [x, y, z]}],\n"
          "'root_translates': ..., 'translation_joint': name}; angles in degrees). numpy values are accepted.")
      .def_static(
          "read",
          [](std::shared_ptr<Skeleton> s, const py::object& path) {
            const std::string p = py::str(py::module_::import("os").attr("fsdecode")(path)).cast<std::string>();
            auto r = std::make_shared<PyIkRig>();
            r->skeleton = std::move(s);
            r->rig = ValueOrThrow(ReadIkRig(*r->skeleton, p));
            return r;
          },
          py::arg("skeleton"), py::arg("path"),
          "A rig from a JSON file (docs/ik-rig.md). ValueError for invalid content (the message starts with the\n"
          "path); ValueError (not_found) or RuntimeError when the file cannot be read.")
      .def_property_readonly("skeleton", [](const PyIkRig& r) { return r.skeleton; })
      .def_property_readonly("num_params", [](const PyIkRig& r) { return r.rig.num_params(); }, "P.")
      .def_property_readonly("num_effectors", [](const PyIkRig& r) { return r.rig.num_effectors(); })
      .def_property_readonly(
          "effector_names",
          [](const PyIkRig& r) {
            std::vector<std::string> n;
            for (int e = 0; e < r.rig.num_effectors(); ++e) n.push_back(r.rig.effector(e).name);
            return n;
          },
          "Effector names in index order.")
      .def(
          "effector",
          [](const PyIkRig& r, const py::object& e) {
            int i = -1;
            if (py::isinstance<py::str>(e)) {
              i = r.rig.FindEffector(e.cast<std::string>());
            } else {
              i = e.cast<int>();
              if (i >= r.rig.num_effectors()) i = -1;
            }
            if (i < 0) throw py::value_error("effector: no effector " + py::repr(e).cast<std::string>() + " in the rig");
            const Effector& x = r.rig.effector(i);
            return py::make_tuple(x.name, x.joint, Vector3ToArray(x.offset));
          },
          py::arg("effector"), "(name, joint index, (3,) offset in the joint's frame) of an effector given by index or name.")
      .def(
          "find_effector", [](const PyIkRig& r, const std::string& n) { return r.rig.FindEffector(n); },
          py::arg("name"), "The index of the effector called name, or -1.")
      .def(
          "joint", [](const PyIkRig& r, const py::object& j) { return r.rig.joint(JointIndex(*r.skeleton, j, "joint")); },
          py::arg("joint"), "The JointModel of a joint given by index or name.")
      .def_property_readonly("root_translates", [](const PyIkRig& r) { return r.rig.desc().root_translates; })
      .def_property_readonly("translated_root", [](const PyIkRig& r) { return r.rig.translated_root(); },
                             "The joint that translates, or -1.")
      .def_property_readonly(
          "param_offsets",
          [](const PyIkRig& r) {
            py::array_t<int32_t> a({static_cast<py::ssize_t>(r.skeleton->num_joints())});
            for (int j = 0; j < r.skeleton->num_joints(); ++j) a.mutable_data()[j] = r.rig.param_offset(j);
            return ReadOnly(a);
          },
          "(J,) int32: each joint's first parameter, -1 when locked.")
      .def_property_readonly("translation_offset", [](const PyIkRig& r) { return r.rig.translation_offset(); },
                             "The root translation's first parameter, or -1.")
      .def_property_readonly(
          "lower_bounds",
          [](const PyIkRig& r) {
            auto b = r.rig.lower_bounds();
            return ReadOnly(Params({b.begin(), b.end()}));
          },
          "(P,) float64 box bounds (-inf where unbounded).")
      .def_property_readonly(
          "upper_bounds",
          [](const PyIkRig& r) {
            auto b = r.rig.upper_bounds();
            return ReadOnly(Params({b.begin(), b.end()}));
          },
          "(P,) float64 box bounds (inf where unbounded).")
      .def(
          "rest_params", [](const PyIkRig& r) { return Params(r.rig.RestParams()); },
          "(P,) parameters of the rest pose, projected into the limits.")
      .def(
          "mid_range_params", [](const PyIkRig& r) { return Params(r.rig.MidRangeParams()); },
          "(P,) parameters at the middle of every range (balls at rest, zero swing).")
      .def(
          "params_to_pose",
          [](const PyIkRig& r, const py::object& x, const py::object& base) {
            CArrayD p = Float64Array(x, "params", {r.rig.num_params()}, "(P,)");
            CheckFinite(p, "params");
            Pose pose = PoseOrRest(*r.skeleton, base, "base");
            r.rig.ParamsToPose<double>(p.data(), &pose);
            return PoseFromCpp(pose);
          },
          py::arg("params"), py::arg("base") = py::none(),
          "The Pose for (P,) parameters: free joints' local rotations (and the root translation) from the\n"
          "parameters, everything else from base (default: the rest pose). Quaternions x, y, z, w.")
      .def(
          "pose_to_params",
          [](const PyIkRig& r, const PyPose& pose) {
            Pose p;
            p.local = PoseToCpp(pose, r.skeleton->num_joints(), "pose");
            std::vector<double> x(r.rig.num_params());
            r.rig.PoseToParams(p, x.data());
            return Params(x);
          },
          py::arg("pose"), "(P,) parameters within limits nearest to a pose, joint by joint.")
      .def(
          "pose_within_limits",
          [](const PyIkRig& r, const PyPose& pose, double tolerance) {
            Pose p;
            p.local = PoseToCpp(pose, r.skeleton->num_joints(), "pose");
            return PoseWithinLimits(r.rig, p, tolerance);
          },
          py::arg("pose"), py::arg("tolerance") = 1e-9, "Whether every free joint lies within its limits (radians).")
      .def(
          "evaluate",
          [](const PyIkRig& r, const py::object& targets, const PyPose& pose) {
            const std::vector<IkTarget> t = TargetsToCpp(r.rig, targets);
            ThrowIfError(ValidateTargets(r.rig, t));
            Pose p;
            p.local = PoseToCpp(pose, r.skeleton->num_joints(), "pose");
            IkReport report;
            EvaluateTargets(r.rig, p, t, &report);
            report.status = WithinTolerance(report, IkSolverOptions{}.position_tolerance,
                                            IkSolverOptions{}.orientation_tolerance)
                                ? IkStatus::kConverged
                                : IkStatus::kUnreachableBestEffort;
            return report;
          },
          py::arg("targets"), py::arg("pose"),
          "Each target's error at a pose by forward kinematics (the measure every solver reports), as an IkReport\n"
          "whose status is 'converged' when within IkSolver's default tolerances.")
      .def("__repr__", [](const PyIkRig& r) {
        return "IkRig(" + std::to_string(r.rig.num_params()) + " params, " + std::to_string(r.rig.num_effectors()) +
               " effectors)";
      });

  // ---- Targets ----
  py::class_<PyIkTarget>(m, "IkTarget", R"doc(
One IK goal for an effector, in model space (the skeleton's root space; for glTF, world space). Made
by position_target, orientation_target, pose_target, aim_target and pole_target; the values (position,
orientation, ...) may be changed between solves, the layout (type, effector, aim up zero or not) is
fixed for an IkSolver.

Attributes:
    type: 'position', 'orientation', 'pose', 'aim' or 'pole'.
    effector: the effector's index (int) or name (str), as given.
    position: (3,) metres: the point (position, pose), or the point aimed at (aim).
    orientation: (4,) unit quaternion in x, y, z, w order: the effector joint's model rotation (orientation, pose).
    axis: (3,) aim axis in the effector joint's frame.
    up: (3,) aim up axis in the joint's frame, or zeros for none.
    pole: (3,) model-space pole point (aim with up; pole targets).
    weight: >= 0 (0 disables the target).
)doc")
      .def_property_readonly("type", [](const PyIkTarget& t) { return std::string(IkTargetTypeName(t.target.type)); })
      .def_property_readonly("effector", [](const PyIkTarget& t) -> py::object {
        if (!t.effector_name.empty()) return py::str(t.effector_name);
        return py::int_(t.target.effector);
      })
      .def_property(
          "position", [](const PyIkTarget& t) { return Vector3ToArray(t.target.position); },
          [](PyIkTarget& t, const py::object& v) { t.target.position = Vector3(v, "position"); }, "(3,) metres, model space.")
      .def_property(
          "orientation", [](const PyIkTarget& t) { return QuaternionToArray(t.target.orientation); },
          [](PyIkTarget& t, const py::object& v) { t.target.orientation = UnitQuaternion(v, "orientation"); },
          "(4,) unit quaternion in x, y, z, w order, model space.")
      .def_property(
          "axis", [](const PyIkTarget& t) { return Vector3ToArray(t.target.axis); },
          [](PyIkTarget& t, const py::object& v) { t.target.axis = Vector3(v, "axis"); }, "(3,) joint frame.")
      .def_property(
          "up", [](const PyIkTarget& t) { return Vector3ToArray(t.target.up); },
          [](PyIkTarget& t, const py::object& v) { t.target.up = Vector3(v, "up"); }, "(3,) joint frame.")
      .def_property(
          "pole", [](const PyIkTarget& t) { return Vector3ToArray(t.target.pole); },
          [](PyIkTarget& t, const py::object& v) { t.target.pole = Vector3(v, "pole"); }, "(3,) model space.")
      .def_property(
          "weight", [](const PyIkTarget& t) { return t.target.weight; },
          [](PyIkTarget& t, double w) { t.target.weight = w; }, ">= 0.")
      .def("__repr__", &TargetRepr);

  const double w = IkTarget{}.weight;
  m.def(
      "position_target",
      [](const py::object& e, const py::object& p, double weight) {
        PyIkTarget t = MakeTarget(IkTargetType::kPosition, e, weight);
        t.target.position = Vector3(p, "position");
        return t;
      },
      py::arg("effector"), py::arg("position"), py::kw_only(), py::arg("weight") = w,
      "The effector point reaches a (3,) model-space position (metres). effector: index or name.");
  m.def(
      "orientation_target",
      [](const py::object& e, const py::object& q, double weight) {
        PyIkTarget t = MakeTarget(IkTargetType::kOrientation, e, weight);
        t.target.orientation = UnitQuaternion(q, "orientation");
        return t;
      },
      py::arg("effector"), py::arg("orientation"), py::kw_only(), py::arg("weight") = w,
      "The effector joint's model rotation equals a (4,) unit quaternion in x, y, z, w order.");
  m.def(
      "pose_target",
      [](const py::object& e, const py::object& p, const py::object& q, double weight) {
        PyIkTarget t = MakeTarget(IkTargetType::kPose, e, weight);
        t.target.position = Vector3(p, "position");
        t.target.orientation = UnitQuaternion(q, "orientation");
        return t;
      },
      py::arg("effector"), py::arg("position"), py::arg("orientation"), py::kw_only(), py::arg("weight") = w,
      "Both: a (3,) position (metres) and a (4,) quaternion in x, y, z, w order, model space.");
  m.def(
      "aim_target",
      [](const py::object& e, const py::object& axis, const py::object& at, const py::object& up,
         const py::object& pole, double weight) {
        PyIkTarget t = MakeTarget(IkTargetType::kAim, e, weight);
        t.target.axis = Vector3(axis, "axis");
        t.target.position = Vector3(at, "at");
        if (up.is_none() != pole.is_none()) throw py::value_error("aim_target: up and pole go together");
        if (!up.is_none()) {
          t.target.up = Vector3(up, "up");
          t.target.pole = Vector3(pole, "pole");
        }
        return t;
      },
      py::arg("effector"), py::arg("axis"), py::arg("at"), py::kw_only(), py::arg("up") = py::none(),
      py::arg("pole") = py::none(), py::arg("weight") = w,
      "The effector joint's (3,) axis (joint frame) points from the effector point at the (3,) model-space point\n"
      "`at`; with up (joint frame) and pole (model space), up turns towards pole.");
  m.def(
      "pole_target",
      [](const py::object& e, const py::object& pole, double weight) {
        PyIkTarget t = MakeTarget(IkTargetType::kPole, e, weight);
        t.target.pole = Vector3(pole, "pole");
        return t;
      },
      py::arg("effector"), py::arg("pole"), py::kw_only(), py::arg("weight") = w,
      "Swivel of the two-bone limb ending at the effector: its middle joint lies in the plane through the limb's\n"
      "root, the effector point and the (3,) model-space pole point, on the pole's side.");

  // ---- Report ----
  py::class_<IkReport>(m, "IkReport", R"doc(
What an IK solve achieved, measured by forward kinematics (the same measure for every solver).

Attributes:
    status: 'converged', 'unreachable_best_effort' (a local best outside tolerance: out of reach or
        blocked by limits), or 'budget_exhausted' (iteration / time budget spent). (Invalid input raises
        ValueError instead.)
    ok: status == 'converged'.
    message: why, for anything but converged.
    position_errors: (N,) per target, metres (aim: the point's distance from the aim ray).
    orientation_errors: (N,) per target, radians (aim: axis to direction; pole: between planes).
    max_position_error, max_orientation_error: over targets with weight > 0.
    iterations: linear solves (IkSolver) or sweeps (CCD, FABRIK), over every attempt.
    restarts: random restarts used. time_us: wall time of the solve, microseconds.
)doc")
      .def_property_readonly("status", [](const IkReport& r) { return std::string(IkStatusName(r.status)); })
      .def_property_readonly("ok", &IkReport::ok)
      .def_readonly("message", &IkReport::message)
      .def_property_readonly("position_errors", [](const IkReport& r) { return Params(r.position_errors); },
                             "(N,) float64 metres.")
      .def_property_readonly("orientation_errors", [](const IkReport& r) { return Params(r.orientation_errors); },
                             "(N,) float64 radians.")
      .def_readonly("max_position_error", &IkReport::max_position_error)
      .def_readonly("max_orientation_error", &IkReport::max_orientation_error)
      .def_readonly("iterations", &IkReport::iterations)
      .def_readonly("restarts", &IkReport::restarts)
      .def_readonly("time_us", &IkReport::time_us)
      .def("__repr__", [](const IkReport& r) {
        char buf[160];
        std::snprintf(buf, sizeof buf, "IkReport('%s', max_position_error=%.3g, iterations=%d, time_us=%.1f)",
                      IkStatusName(r.status), r.max_position_error, r.iterations, r.time_us);
        return std::string(buf);
      });

  // ---- IkSolver ----
  const std::string solver_doc = OptionsDoc(R"doc(
Every target at once over the rig's free joints by bounded Levenberg-Marquardt (ik_solver.h). Built
once for a rig and a target layout (types, effectors, aim up or not), reused every frame. The solver
that runs is `backend`: 'builtin' (rigsolve's own, the default: no allocation per solve) or 'ceres'
(Ceres itself, through a ceres::Problem).

IkSolver(rig, targets, **options). Keyword options (defaults from the C++ IkSolverOptions):
)doc",
                                                SolverTable().Doc(IkSolverOptions{}), R"doc(
Raises:
    ValueError: invalid options or targets (the C++ message names the field or target).
    TypeError: an unknown keyword or a value of the wrong type.
)doc");
  py::class_<PyIkSolver>(m, "IkSolver", solver_doc.c_str())
      .def(py::init(&MakeSolver), py::arg("rig"), py::arg("targets"))
      .def("solve", &Solve, py::arg("targets"), py::arg("pose") = py::none(), R"doc(
Solves for the targets (same layout as at construction; model space) from `pose` (default: the rest
pose; with start='pose' the warm start), releasing the GIL.

Returns:
    (pose, report): a new Pose (free joints' local rotations and the root translation solved, every
    other value kept from the input; quaternions x, y, z, w) and an IkReport. Out-of-reach targets give
    status 'unreachable_best_effort' and the best pose found, within limits.

Raises:
    ValueError: invalid input (targets that differ from the layout, NaN/Inf, a pose of the wrong size),
        with the solver's message; the input pose is never modified.
)doc")
      .def_property_readonly(
          "options", [](const PyIkSolver& s) { return SolverTable().ToDict(s.solver->options()); },
          "The options in use, as a dict (keyword name -> value).")
      .def(
          "set_options",
          [](PyIkSolver& s, const py::kwargs& kw) {
            IkSolverOptions o = s.solver->options();
            ApplySolverOptions(kw, &o, "set_options");
            std::lock_guard<std::mutex> lock(s.mutex);
            ThrowIfError(s.solver->SetOptions(o));
          },
          "Changes some options (keywords as for the constructor); nothing is reallocated.")
      .def_property_readonly("rig", [](const PyIkSolver& s) { return s.rig; })
      .def_property_readonly("num_residuals", [](const PyIkSolver& s) { return s.solver->num_residuals(); },
                             "Target residual rows (regularisation excluded).");

  const std::string ccd_doc = OptionsDoc(R"doc(
Cyclic coordinate descent over an IkRig (ccd.h): position, orientation and pose targets; rotations
only (a translating root keeps its translation); every pose within limits.

solve_ccd(rig, targets, pose=None, **options) -> (Pose, IkReport), starting from pose (default rest),
releasing the GIL. Keyword options (defaults from the C++ CcdOptions):
)doc",
                                             CcdTable().Doc(CcdOptions{}),
                                             "\nRaises ValueError for invalid options, aim / pole targets, NaN/Inf or a "
                                             "pose of the wrong size (the C++ message).\n");
  m.def(
      "solve_ccd",
      [](const PyIkRig& rig, const py::object& targets, const py::object& pose, const py::kwargs& kw) {
        return IterativeSolve(CcdTable(), "solve_ccd", rig, targets, pose, kw,
                              [](const IkRig& r, const std::vector<IkTarget>& t, const CcdOptions& o, Pose* p) {
                                return SolveCcd(r, t, o, p);
                              });
      },
      py::arg("rig"), py::arg("targets"), py::arg("pose") = py::none(), ccd_doc.c_str());

  const std::string fabrik_doc = OptionsDoc(R"doc(
FABRIK over an IkRig (fabrik.h): position targets only, on chains; rotations only; every pose within
limits.

solve_fabrik(rig, targets, pose=None, **options) -> (Pose, IkReport), starting from pose (default
rest), releasing the GIL. Keyword options (defaults from the C++ FabrikOptions):
)doc",
                                                FabrikTable().Doc(FabrikOptions{}),
                                                "\nRaises ValueError for invalid options, non-position targets, "
                                                "NaN/Inf or a pose of the wrong size (the C++ message).\n");
  m.def(
      "solve_fabrik",
      [](const PyIkRig& rig, const py::object& targets, const py::object& pose, const py::kwargs& kw) {
        return IterativeSolve(FabrikTable(), "solve_fabrik", rig, targets, pose, kw,
                              [](const IkRig& r, const std::vector<IkTarget>& t, const FabrikOptions& o, Pose* p) {
                                return SolveFabrik(r, t, o, p);
                              });
      },
      py::arg("rig"), py::arg("targets"), py::arg("pose") = py::none(), fabrik_doc.c_str());

  // ---- Analytic jobs ----
  const TwoBoneIkJob tb;
  auto tuple3 = [](const Eigen::Vector3d& v) { return py::make_tuple(v.x(), v.y(), v.z()); };
  m.def(
      "two_bone_ik",
      [](const Skeleton& s, const PyPose& pose, const py::object& start, const py::object& mid, const py::object& end,
         const py::object& target, const py::object& pole_vector, const py::object& mid_axis,
         const py::object& end_offset, double twist_angle, double soften, double weight) {
        TwoBoneIkJob job;
        job.target = Vector3(target, "target");
        job.pole_vector = Vector3(pole_vector, "pole_vector");
        job.mid_axis = Vector3(mid_axis, "mid_axis");
        job.end_offset = Vector3(end_offset, "end_offset");
        job.twist_angle = twist_angle;
        job.soften = soften;
        job.weight = weight;
        const int a = JointIndex(s, start, "start"), b = JointIndex(s, mid, "mid"), c = JointIndex(s, end, "end");
        Pose p;
        p.local = PoseToCpp(pose, s.num_joints(), "pose");
        TwoBoneIkResult r;
        ThrowIfError(ApplyTwoBoneIk(s, a, b, c, job, &p, &r));
        return py::make_tuple(PoseFromCpp(p), r.reached);
      },
      py::arg("skeleton"), py::arg("pose"), py::arg("start"), py::arg("mid"), py::arg("end"), py::arg("target"),
      py::kw_only(), py::arg("pole_vector") = tuple3(tb.pole_vector), py::arg("mid_axis") = tuple3(tb.mid_axis),
      py::arg("end_offset") = tuple3(tb.end_offset), py::arg("twist_angle") = tb.twist_angle,
      py::arg("soften") = tb.soften, py::arg("weight") = tb.weight, R"doc(
Analytic two-bone IK (two_bone.h): turns the start (hip, shoulder) and middle (knee, elbow) joints so
that the end joint's point reaches `target`, the limb's swivel set by pole_vector. No joint limits.

Args:
    skeleton, pose: the pose to correct (not modified).
    start, mid, end: joints (index or name); start an ancestor of mid, mid of end.
    target: (3,) model space, metres.
    pole_vector: (3,) model-space direction the middle joint points to.
    mid_axis: (3,) the middle joint's hinge axis in its local space; a positive rotation opens the limb.
    end_offset: (3,) the reaching point in the end joint's local space.
    twist_angle: extra swivel about the start->target line, radians.
    soften: in [0, 1], the fraction of the reach over which the end eases into full extension.
    weight: in [0, 1], blend from no correction to the full one.

Returns:
    (pose, reached): a new Pose (local rotations of start and mid corrected; quaternions x, y, z, w)
    and whether the end lands on the target.

Raises:
    ValueError: the job's checks (zero bones, an axis parallel to a bone, a pole on the target line,
        NaN/Inf, ...) with the C++ message.
)doc");
  const AimIkJob aj;
  m.def(
      "aim_ik",
      [](const Skeleton& s, const PyPose& pose, const py::object& joint, const py::object& target,
         const py::object& forward, const py::object& up, const py::object& pole_vector, const py::object& offset,
         double twist_angle, double weight) {
        AimIkJob job;
        job.target = Vector3(target, "target");
        job.forward = Vector3(forward, "forward");
        job.up = up.is_none() ? Eigen::Vector3d::Zero() : Vector3(up, "up");
        job.pole_vector = Vector3(pole_vector, "pole_vector");
        job.offset = Vector3(offset, "offset");
        job.twist_angle = twist_angle;
        job.weight = weight;
        const int j = JointIndex(s, joint, "joint");
        Pose p;
        p.local = PoseToCpp(pose, s.num_joints(), "pose");
        AimIkResult r;
        ThrowIfError(ApplyAimIk(s, j, job, &p, &r));
        return py::make_tuple(PoseFromCpp(p), r.reached);
      },
      py::arg("skeleton"), py::arg("pose"), py::arg("joint"), py::arg("target"), py::kw_only(),
      py::arg("forward") = tuple3(aj.forward), py::arg("up") = tuple3(aj.up),
      py::arg("pole_vector") = tuple3(aj.pole_vector), py::arg("offset") = tuple3(aj.offset),
      py::arg("twist_angle") = aj.twist_angle, py::arg("weight") = aj.weight, R"doc(
Analytic aim (look-at) IK (aim.h): turns one joint so that its `forward` axis, from `offset`, points
at `target`, with `up` turned towards pole_vector. No joint limits.

Args:
    skeleton, pose: the pose to correct (not modified).
    joint: the aiming joint (index or name).
    target: (3,) model space, metres.
    forward, up, offset: (3,) in the joint's local space; up None for the shortest aiming rotation.
    pole_vector: (3,) model-space direction for up.
    twist_angle: radians about the joint->target line. weight: in [0, 1].

Returns:
    (pose, reached): a new Pose (the joint's local rotation corrected; quaternions x, y, z, w) and
    whether the aim ray passes through the target.

Raises:
    ValueError: the job's checks (up parallel to forward, target at the joint, NaN/Inf, ...).
)doc");
}

}  // namespace rigsolve::python
