// rig/: Skeleton, Pose, forward kinematics, skinning matrices, animations, rotation helpers.
#include <pybind11/stl.h>

#include <algorithm>
#include <cctype>
#include <climits>
#include <cmath>
#include <cstdio>

#include "common.h"
#include "rigsolve/rig/animation.h"
#include "rigsolve/rig/fk.h"
#include "rigsolve/rig/quaternion.h"
#include "types.h"

namespace rigsolve::python {

// ---- Pose conversions ------------------------------------------------------------------------------

PyPose PoseFromCpp(const Pose& pose) {
  const py::ssize_t j = pose.num_joints();
  PyPose p{CArrayD({j, py::ssize_t{3}}), CArrayD({j, py::ssize_t{4}}), CArrayD({j, py::ssize_t{3}})};
  double* t = p.translations.mutable_data();
  double* r = p.rotations.mutable_data();
  double* s = p.scales.mutable_data();
  for (py::ssize_t i = 0; i < j; ++i) {
    const Transform<double>& x = pose.local[i];
    for (int c = 0; c < 3; ++c) t[3 * i + c] = x.translation[c];
    for (int c = 0; c < 4; ++c) r[4 * i + c] = x.rotation.coeffs()[c];  // Eigen stores x y z w
    for (int c = 0; c < 3; ++c) s[3 * i + c] = x.scale[c];
  }
  return p;
}

namespace {

std::vector<Transform<double>> TrsArraysToCpp(const CArrayD& t, const CArrayD& r, const CArrayD* s,
                                              const std::string& prefix) {
  CheckFinite(t, prefix + "translations");
  CheckFinite(r, prefix + "rotations");
  if (s) CheckFinite(*s, prefix + "scales");
  const py::ssize_t j = t.shape(0);
  std::vector<Transform<double>> out(j);
  for (py::ssize_t i = 0; i < j; ++i) {
    out[i].translation = Eigen::Map<const Eigen::Vector3d>(t.data() + 3 * i);
    Eigen::Quaterniond q = FromXyzw(r.data() + 4 * i);
    const double n = q.norm();
    if (!(std::abs(n - 1) <= 1e-3)) {
      throw py::value_error(prefix + "rotations[" + std::to_string(i) + "]: norm " + std::to_string(n) +
                            " is not 1 (quaternions are unit, in x, y, z, w order)");
    }
    q.normalize();
    out[i].rotation = q;
    if (s) out[i].scale = Eigen::Map<const Eigen::Vector3d>(s->data() + 3 * i);
  }
  return out;
}

}  // namespace

std::vector<Transform<double>> PoseToCpp(const PyPose& pose, py::ssize_t num_joints, const std::string& name) {
  const py::ssize_t j = num_joints >= 0 ? num_joints : pose.num_joints();
  const std::string prefix = name.empty() ? "" : name + ".";
  CheckShape(pose.translations, prefix + "translations", {j, 3}, "(J, 3)");
  CheckShape(pose.rotations, prefix + "rotations", {j, 4}, "(J, 4)");
  CheckShape(pose.scales, prefix + "scales", {j, 3}, "(J, 3)");
  return TrsArraysToCpp(pose.translations, pose.rotations, &pose.scales, prefix);
}

std::vector<Transform<double>> TrsToCpp(const py::object& translations, const py::object& rotations,
                                        const py::object& scales, py::ssize_t num_joints) {
  const py::ssize_t j = num_joints;
  CArrayD t = Float64Array(translations, "translations", {j, 3}, "(J, 3)");
  CArrayD r = Float64Array(rotations, "rotations", {j, 4}, "(J, 4)");
  if (scales.is_none()) return TrsArraysToCpp(t, r, nullptr, "");
  CArrayD s = Float64Array(scales, "scales", {j, 3}, "(J, 3)");
  return TrsArraysToCpp(t, r, &s, "");
}

namespace {

// ---- Skeleton ----------------------------------------------------------------------------------------

// A (rows, width) float64 array filled with `value`, column `column` (if >= 0) with `column_value`.
CArrayD Filled(py::ssize_t rows, py::ssize_t width, double value, py::ssize_t column, double column_value) {
  CArrayD a({rows, width});
  double* p = a.mutable_data();
  for (py::ssize_t i = 0; i < rows; ++i) {
    for (py::ssize_t c = 0; c < width; ++c) p[i * width + c] = c == column ? column_value : value;
  }
  return a;
}

CArrayD Copy(const CArrayD& a) {
  std::vector<py::ssize_t> shape(a.shape(), a.shape() + a.ndim());
  CArrayD out(shape);
  std::copy(a.data(), a.data() + a.size(), out.mutable_data());
  return out;
}

int CheckedInt(int64_t v, const std::string& what) {
  if (v < INT_MIN || v > INT_MAX) throw py::value_error(what + " = " + std::to_string(v) + " does not fit in int");
  return static_cast<int>(v);
}

std::shared_ptr<Skeleton> BuildSkeleton(const std::vector<std::string>& names, const py::object& parents,
                                        const py::object& translations, const py::object& rotations,
                                        const py::object& scales, const py::object& inverse_binds,
                                        const py::object& source_indices) {
  const py::ssize_t j = static_cast<py::ssize_t>(names.size());
  py::array_t<int64_t, py::array::c_style> par = Int64Array(parents, "parents", {j}, "(J,)");
  RawSkeleton raw;
  raw.joints.resize(j);
  for (py::ssize_t i = 0; i < j; ++i) {
    raw.joints[i].name = names[i];
    raw.joints[i].parent = CheckedInt(par.data()[i], "parents[" + std::to_string(i) + "]");
  }
  {
    // Defaults: zero translations, identity rotations (x, y, z, w = 0, 0, 0, 1), unit scales.
    py::object t = translations.is_none() ? py::object(Filled(j, 3, 0.0, -1, 0.0))
                                          : py::reinterpret_borrow<py::object>(translations);
    py::object r =
        rotations.is_none() ? py::object(Filled(j, 4, 0.0, 3, 1.0)) : py::reinterpret_borrow<py::object>(rotations);
    std::vector<Transform<double>> rest = TrsToCpp(t, r, scales, j);
    for (py::ssize_t i = 0; i < j; ++i) raw.joints[i].rest_local = rest[i];
  }
  if (!source_indices.is_none()) {
    py::array_t<int64_t, py::array::c_style> src = Int64Array(source_indices, "source_indices", {j}, "(J,)");
    for (py::ssize_t i = 0; i < j; ++i) {
      raw.joints[i].source_index = CheckedInt(src.data()[i], "source_indices[" + std::to_string(i) + "]");
    }
  }
  if (!inverse_binds.is_none()) {
    std::vector<Affine3<double>> ib = ArrayToAffines(inverse_binds, "inverse_binds", j);
    for (py::ssize_t i = 0; i < j; ++i) raw.joints[i].inverse_bind = ib[i];
    return std::make_shared<Skeleton>(ValueOrThrow(Skeleton::Build(raw)));
  }
  // No inverse binds: bind at the rest pose (inverse of each joint's rest model transform), so that
  // skinning with the rest pose gives the rest mesh back.
  Skeleton first = ValueOrThrow(Skeleton::Build(raw));
  std::vector<Affine3<double>> model(first.num_joints());
  LocalToModel<double>(first, first.rest_locals(), model);
  RawSkeleton ordered = first.ToRaw();
  for (int i = 0; i < first.num_joints(); ++i) {
    const double det = model[i].linear().determinant();
    if (!(std::abs(det) > 1e-12)) {
      throw py::value_error("joint '" + first.name(i) +
                            "': its rest model transform is singular (a zero scale), so its inverse bind "
                            "matrix cannot be derived; pass inverse_binds");
    }
    ordered.joints[i].inverse_bind = model[i].inverse();
  }
  return std::make_shared<Skeleton>(ValueOrThrow(Skeleton::Build(ordered)));
}

template <typename F>
py::array PerJoint(const Skeleton& s, py::ssize_t width, F f) {
  const py::ssize_t j = s.num_joints();
  py::array_t<double> a({j, width});
  double* p = a.mutable_data();
  for (py::ssize_t i = 0; i < j; ++i) f(static_cast<int>(i), p + i * width);
  return ReadOnly(a);
}

py::array IntPerJoint(const Skeleton& s, int (Skeleton::*get)(int) const) {
  py::array_t<int32_t> a({static_cast<py::ssize_t>(s.num_joints())});
  for (int i = 0; i < s.num_joints(); ++i) a.mutable_data()[i] = (s.*get)(i);
  return ReadOnly(a);
}

std::string SkeletonRepr(const Skeleton& s) {
  std::string r = "Skeleton(" + std::to_string(s.num_joints()) + " joints: ";
  for (int i = 0; i < s.num_joints() && i < 4; ++i) r += (i ? ", '" : "'") + s.name(i) + "'";
  if (s.num_joints() > 4) r += ", ...";
  return r + ")";
}

// ---- Animation ------------------------------------------------------------------------------------

ChannelPath ParsePath(const std::string& path) {
  for (ChannelPath p : {ChannelPath::kTranslation, ChannelPath::kRotation, ChannelPath::kScale}) {
    if (path == ChannelPathName(p)) return p;
  }
  throw py::value_error("path: '" + path + "' is not one of 'translation', 'rotation', 'scale'");
}

Interpolation ParseInterpolation(std::string name) {
  for (char& c : name) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  for (Interpolation i : {Interpolation::kStep, Interpolation::kLinear, Interpolation::kCubicSpline}) {
    if (name == InterpolationName(i)) return i;
  }
  throw py::value_error("interpolation: '" + name + "' is not one of 'step', 'linear', 'cubicspline'");
}

std::string LowerInterpolation(Interpolation i) {
  std::string s = InterpolationName(i);
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

AnimationChannel MakeChannel(int target, const std::string& path, const py::object& times, const py::object& values,
                             const std::string& interpolation) {
  AnimationChannel c;
  c.target = target;
  c.path = ParsePath(path);
  c.interpolation = ParseInterpolation(interpolation);
  CArrayD t = Float64Array(times, "times", {-1}, "(K,)");
  c.times.assign(t.data(), t.data() + t.size());
  const py::ssize_t width = c.path == ChannelPath::kRotation ? 4 : 3;
  const py::ssize_t rows = t.shape(0) * (c.interpolation == Interpolation::kCubicSpline ? 3 : 1);
  CArrayD v = Float64Array(values, "values", {rows, width},
                           c.interpolation == Interpolation::kCubicSpline ? (width == 4 ? "(3K, 4)" : "(3K, 3)")
                                                                          : (width == 4 ? "(K, 4)" : "(K, 3)"));
  c.values.resize(rows, Eigen::Vector4d::Zero());
  for (py::ssize_t k = 0; k < rows; ++k) {
    for (py::ssize_t i = 0; i < width; ++i) c.values[k][i] = v.data()[k * width + i];
  }
  return c;
}

MorphWeightChannel MakeMorphChannel(int target, const py::object& times, const py::object& values,
                                    const std::string& interpolation) {
  MorphWeightChannel c;
  c.target = target;
  c.interpolation = ParseInterpolation(interpolation);
  CArrayD t = Float64Array(times, "times", {-1}, "(K,)");
  c.times.assign(t.data(), t.data() + t.size());
  const py::ssize_t rows = t.shape(0) * (c.interpolation == Interpolation::kCubicSpline ? 3 : 1);
  CArrayD v = Float64Array(values, "values", {rows, -1},
                           c.interpolation == Interpolation::kCubicSpline ? "(3K, N)" : "(K, N)");
  c.num_weights = static_cast<int>(v.shape(1));
  c.values.assign(v.data(), v.data() + v.size());
  return c;
}

std::shared_ptr<Animation> MakeAnimation(std::string name, std::vector<AnimationChannel> channels,
                                         std::vector<MorphWeightChannel> morph_channels) {
  auto a = std::make_shared<Animation>();
  a->name = std::move(name);
  a->channels = std::move(channels);
  a->morph_channels = std::move(morph_channels);
  ThrowIfError(a->Validate());
  return a;
}

// The morph weights of `node` at t: a new (N,) array, or `defaults` (copied; None stays None) when no
// channel targets the node.
py::object SampleMorph(const Animation& a, int node, double t, const py::object& defaults) {
  if (!std::isfinite(t)) throw py::value_error("t: time " + std::to_string(t) + " is not finite");
  const MorphWeightChannel* channel = nullptr;
  for (const MorphWeightChannel& c : a.morph_channels) {
    if (c.target == node) channel = &c;
  }
  if (channel == nullptr) {
    if (defaults.is_none()) return py::none();
    CArrayD d = Float64Array(defaults, "defaults", {-1}, "(N,)");
    return py::array_t<double>(d.shape(0), d.data());
  }
  py::array_t<double> out(channel->num_weights);
  std::vector<double> w(static_cast<size_t>(channel->num_weights), 0.0);
  SampleMorphWeights(a, node, t, w);
  std::copy(w.begin(), w.end(), out.mutable_data());
  return out;
}

PyPose Sample(const Animation& a, const Skeleton& s, double t, const std::optional<PyPose>& base) {
  if (!std::isfinite(t)) throw py::value_error("t: time " + std::to_string(t) + " is not finite");
  Pose pose;
  if (base) {
    pose.local = PoseToCpp(*base, s.num_joints(), "base");
  } else {
    pose = RestPose(s);
  }
  SampleAnimation(a, s, t, &pose);
  return PoseFromCpp(pose);
}

// ---- Rotation helpers ----------------------------------------------------------------------------------

py::array AxisAngleToQuaternion(const py::object& rotvec) {
  py::array a = AsArray(rotvec, "rotvec");
  RequireReal(a, "rotvec");
  const bool single = a.ndim() == 1;
  if (!((single && a.shape(0) == 3) || (a.ndim() == 2 && a.shape(1) == 3))) {
    throw py::value_error("rotvec: expected shape (3,) or (N, 3), got " + ShapeString(a));
  }
  CArrayD v = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
  CheckFinite(v, "rotvec");
  const py::ssize_t n = single ? 1 : v.shape(0);
  py::array_t<double> q = single ? py::array_t<double>({py::ssize_t{4}}) : py::array_t<double>({n, py::ssize_t{4}});
  for (py::ssize_t i = 0; i < n; ++i) {
    const Eigen::Quaterniond r = AngleAxisToQuaternion<double>(Eigen::Map<const Eigen::Vector3d>(v.data() + 3 * i));
    Eigen::Map<Eigen::Vector4d>(q.mutable_data() + 4 * i) = r.normalized().coeffs();
  }
  return q;
}

py::array QuaternionToAxisAngle(const py::object& quaternions) {
  py::array a = AsArray(quaternions, "quaternions");
  RequireReal(a, "quaternions");
  const bool single = a.ndim() == 1;
  if (!((single && a.shape(0) == 4) || (a.ndim() == 2 && a.shape(1) == 4))) {
    throw py::value_error("quaternions: expected shape (4,) or (N, 4), got " + ShapeString(a));
  }
  CArrayD v = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
  CheckFinite(v, "quaternions");
  const py::ssize_t n = single ? 1 : v.shape(0);
  py::array_t<double> out = single ? py::array_t<double>({py::ssize_t{3}}) : py::array_t<double>({n, py::ssize_t{3}});
  for (py::ssize_t i = 0; i < n; ++i) {
    Eigen::Quaterniond q = FromXyzw(v.data() + 4 * i);
    if (!(q.norm() > 1e-12)) throw py::value_error("quaternions[" + std::to_string(i) + "] is zero");
    q.normalize();
    Eigen::Map<Eigen::Vector3d>(out.mutable_data() + 3 * i) = QuaternionToAngleAxis<double>(q);
  }
  return out;
}

}  // namespace

void BindRig(py::module_& m) {
  // ---- Pose ----
  py::class_<PyPose>(m, "Pose", R"doc(
Local transforms of every joint, in a skeleton's joint order: the input of forward kinematics.

Each joint's transform is in its parent's space (model space for a root) and maps a point as
p' = t + R(q) (s * p): scale, then rotate, then translate. Metres and unit quaternions.

Attributes (float64 numpy arrays, C-contiguous; edit them in place or assign new ones of the same shape):
    translations: (J, 3) metres, in the parent joint's space.
    rotations: (J, 4) unit quaternions in x, y, z, w order (glTF's and Eigen's order).
    scales: (J, 3) per-axis scale factors.

Pose(translations, rotations, scales) copies the three arrays; Pose(skeleton) is the skeleton's rest
pose (skeleton.rest_pose() too).
)doc")
      .def(py::init([](const py::object& t, const py::object& r, const py::object& s) {
             CArrayD ta = Float64Array(t, "translations", {-1, 3}, "(J, 3)");
             const py::ssize_t j = ta.shape(0);
             CArrayD ra = Float64Array(r, "rotations", {j, 4}, "(J, 4)");
             CArrayD sa = Float64Array(s, "scales", {j, 3}, "(J, 3)");
             // Own copies: a Pose never aliases the caller's arrays.
             return PyPose{Copy(ta), Copy(ra), Copy(sa)};
           }),
           py::arg("translations"), py::arg("rotations"), py::arg("scales"),
           "Copies (J, 3) translations (metres), (J, 4) rotations (unit quaternions, x, y, z, w order) and\n"
           "(J, 3) scales into a new pose.")
      .def(py::init([](const Skeleton& s) { return PoseFromCpp(RestPose(s)); }), py::arg("skeleton"),
           "The skeleton's rest pose.")
      .def_property_readonly("num_joints", &PyPose::num_joints, "J, the number of joints.")
      .def_property(
          "translations", [](const PyPose& p) { return p.translations; },
          [](PyPose& p, const py::object& v) {
            p.translations = Float64Array(v, "translations", {p.num_joints(), 3}, "(J, 3)");
          },
          "(J, 3) float64: each joint's translation in its parent's space, metres.")
      .def_property(
          "rotations", [](const PyPose& p) { return p.rotations; },
          [](PyPose& p, const py::object& v) {
            p.rotations = Float64Array(v, "rotations", {p.num_joints(), 4}, "(J, 4)");
          },
          "(J, 4) float64: each joint's rotation relative to its parent, unit quaternions in x, y, z, w order.")
      .def_property(
          "scales", [](const PyPose& p) { return p.scales; },
          [](PyPose& p, const py::object& v) {
            p.scales = Float64Array(v, "scales", {p.num_joints(), 3}, "(J, 3)");
          },
          "(J, 3) float64: each joint's per-axis scale.")
      .def(
          "copy",
          [](const PyPose& p) {
            return PyPose{Copy(p.translations), Copy(p.rotations), Copy(p.scales)};
          },
          "A deep copy (new arrays).")
      .def("__len__", &PyPose::num_joints)
      .def("__repr__", [](const PyPose& p) { return "Pose(" + std::to_string(p.num_joints()) + " joints)"; });

  // ---- Skeleton ----
  py::class_<Skeleton, std::shared_ptr<Skeleton>>(m, "Skeleton", R"doc(
An immutable joint hierarchy: names, parents, rest local transforms and inverse bind matrices.

Joints are stored depth-first (every parent before its children, each subtree contiguous). The
constructor reorders its input to that order when needed: `source_indices[j]` tells where joint j came
from (its row in the constructor's arrays unless `source_indices` was given; for a skeleton read from
glTF, the node index). Look joints up with find_joint(name) rather than assuming the input order.

Spaces and shapes: rest_translations (J, 3), rest_rotations (J, 4) and rest_scales (J, 3) are each
joint's rest transform in its parent's space (model space for a root); parents (J,) int32;
inverse_binds (J, 4, 4): inverse_binds[j] maps model space to joint j's space at bind time (glTF's
inverseBindMatrices). Metres, radians; quaternions in x, y, z, w order.

Array properties are read-only snapshots (the skeleton never changes).
)doc")
      .def(py::init(&BuildSkeleton), py::arg("names"), py::arg("parents"), py::arg("translations") = py::none(),
           py::arg("rotations") = py::none(), py::arg("scales") = py::none(), py::arg("inverse_binds") = py::none(),
           py::arg("source_indices") = py::none(), R"doc(
Builds and validates a skeleton from numpy arrays (J joints in any order).

Args:
    names: J unique, non-empty joint names.
    parents: (J,) integers, each the parent's row in these arrays, or -1 for a root (several roots are allowed).
    translations: (J, 3) rest translations in the parent's space, metres (default zeros).
    rotations: (J, 4) rest rotations, unit quaternions in x, y, z, w order (default identity; norms
        within 1e-3 of 1 are normalised).
    scales: (J, 3) rest scales (default ones).
    inverse_binds: (J, 4, 4) or (J, 3, 4) inverse bind matrices (model space -> joint space at bind
        time). Default: the inverse of each joint's rest model transform, i.e. the mesh is bound in the
        rest pose, so skinning the rest pose returns the rest mesh.
    source_indices: (J,) unique integers to remember for each joint (default: its row).

Raises:
    ValueError: empty or repeated names, a parent out of range or a cycle, NaN/Inf, a non-unit rotation,
        wrong shapes, more than 65535 joints (the C++ message names the joint).
    TypeError: a non-numeric array.
)doc")
      .def_property_readonly("num_joints", &Skeleton::num_joints, "J, the number of joints.")
      .def("__len__", &Skeleton::num_joints)
      .def_property_readonly(
          "names",
          [](const Skeleton& s) {
            std::vector<std::string> n;
            for (int i = 0; i < s.num_joints(); ++i) n.push_back(s.name(i));
            return n;
          },
          "The J joint names, in skeleton (depth-first) order.")
      .def_property_readonly(
          "parents", [](const Skeleton& s) { return IntPerJoint(s, &Skeleton::parent); },
          "(J,) int32: each joint's parent (an index into this skeleton, always smaller than the joint's own), "
          "or -1 for a root.")
      .def_property_readonly(
          "subtree_ends", [](const Skeleton& s) { return IntPerJoint(s, &Skeleton::subtree_end); },
          "(J,) int32: one past the last descendant of each joint (its descendants are j+1 .. subtree_ends[j]-1).")
      .def_property_readonly(
          "source_indices", [](const Skeleton& s) { return IntPerJoint(s, &Skeleton::source_index); },
          "(J,) int32: where each joint came from (the constructor's row, or the glTF node index).")
      .def_property_readonly(
          "rest_translations",
          [](const Skeleton& s) {
            return PerJoint(s, 3,
                            [&](int j, double* p) { Eigen::Map<Eigen::Vector3d>{p} = s.rest_local(j).translation; });
          },
          "(J, 3) float64: rest translation of each joint in its parent's space, metres.")
      .def_property_readonly(
          "rest_rotations",
          [](const Skeleton& s) {
            return PerJoint(
                s, 4, [&](int j, double* p) { Eigen::Map<Eigen::Vector4d>{p} = s.rest_local(j).rotation.coeffs(); });
          },
          "(J, 4) float64: rest rotation of each joint relative to its parent, unit quaternions in x, y, z, w order.")
      .def_property_readonly(
          "rest_scales",
          [](const Skeleton& s) {
            return PerJoint(s, 3, [&](int j, double* p) { Eigen::Map<Eigen::Vector3d>{p} = s.rest_local(j).scale; });
          },
          "(J, 3) float64: rest scale of each joint.")
      .def_property_readonly(
          "inverse_binds",
          [](const Skeleton& s) {
            std::vector<Affine3<double>> m(s.inverse_binds().begin(), s.inverse_binds().end());
            return ReadOnly(AffinesToArray(m));
          },
          "(J, 4, 4) float64: inverse bind matrices, model space -> joint space at bind time.")
      .def("find_joint", &Skeleton::FindJoint, py::arg("name"), "The index of the joint called `name`, or -1.")
      .def("find_source", &Skeleton::FindSource, py::arg("source_index"),
           "The index of the joint whose source index (constructor row or glTF node) is `source_index`, or -1.")
      .def(
          "rest_pose", [](const Skeleton& s) { return PoseFromCpp(RestPose(s)); },
          "The rest pose as a Pose (quaternions in x, y, z, w order).")
      .def("__repr__", &SkeletonRepr);

  // ---- Forward kinematics ----
  m.def(
      "forward_kinematics",
      [](const Skeleton& s, const PyPose& pose) {
        std::vector<Transform<double>> local = PoseToCpp(pose, s.num_joints(), "pose");
        std::vector<Affine3<double>> model(s.num_joints());
        LocalToModel<double>(s, local, model);
        return AffinesToArray(model);
      },
      py::arg("skeleton"), py::arg("pose"), R"doc(
Forward kinematics: local joint transforms to model space.

Args:
    skeleton: the joint hierarchy.
    pose: a Pose with J joints (rotations: unit quaternions in x, y, z, w order).

Returns:
    (J, 4, 4) float64: model[j] maps joint j's space to model space (metres), model[j] =
    model[parent[j]] @ local[j].

Raises:
    ValueError: shapes that do not match the skeleton, NaN/Inf, a rotation whose norm is not within 1e-3 of 1.
)doc");
  m.def(
      "forward_kinematics",
      [](const Skeleton& s, const py::object& translations, const py::object& rotations, const py::object& scales) {
        std::vector<Transform<double>> local = TrsToCpp(translations, rotations, scales, s.num_joints());
        std::vector<Affine3<double>> model(s.num_joints());
        LocalToModel<double>(s, local, model);
        return AffinesToArray(model);
      },
      py::arg("skeleton"), py::arg("translations"), py::arg("rotations"), py::arg("scales") = py::none(), R"doc(
Forward kinematics from loose arrays: translations (J, 3) metres, rotations (J, 4) unit quaternions in
x, y, z, w order, scales (J, 3) or None (ones), each joint's local transform in its parent's space.
Returns (J, 4, 4) float64 model-space matrices.
)doc");

  m.def(
      "skinning_matrices",
      [](const Skeleton& s, const PyPose& pose) {
        std::vector<Transform<double>> local = PoseToCpp(pose, s.num_joints(), "pose");
        std::vector<Affine3<double>> model(s.num_joints()), skin(s.num_joints());
        LocalToModel<double>(s, local, model);
        SkinningMatrices<double>(s, model, skin);
        return AffinesToArray(skin);
      },
      py::arg("skeleton"), py::arg("pose"), R"doc(
Skinning matrices of a pose: forward kinematics, then model[j] @ inverse_binds[j].

Args:
    skeleton: the joint hierarchy (with its inverse bind matrices).
    pose: a Pose with J joints (rotations: unit quaternions in x, y, z, w order).

Returns:
    (J, 4, 4) float64: skinning[j] maps a bind-time model-space vertex to its posed model-space
    position under joint j alone: the input of skin_lbs / skin_dqs / skin_cor / skin_blend.
)doc");
  m.def(
      "skinning_matrices",
      [](const Skeleton& s, const py::object& model) {
        std::vector<Affine3<double>> mm = ArrayToAffines(model, "model", s.num_joints());
        std::vector<Affine3<double>> skin(s.num_joints());
        SkinningMatrices<double>(s, mm, skin);
        return AffinesToArray(skin);
      },
      py::arg("skeleton"), py::arg("model"),
      "Skinning matrices from (J, 4, 4) model-space joint matrices (forward_kinematics' output):\n"
      "model[j] @ inverse_binds[j], (J, 4, 4) float64.");

  // ---- Animation ----
  py::class_<AnimationChannel>(m, "AnimationChannel", R"doc(
One keyframed property of one joint (immutable).

Attributes:
    target: the source index of the joint it drives (Skeleton.source_indices; for glTF, the node index).
    path: 'translation' (metres), 'rotation' (unit quaternions in x, y, z, w order) or 'scale'.
    interpolation: 'step', 'linear' (slerp for rotations) or 'cubicspline' (glTF's Hermite form).
    times: (K,) float64 key times in seconds, strictly increasing.
    values: (K, 3) for translation / scale, (K, 4) for rotation (x, y, z, w); 'cubicspline' holds 3K
        rows: (in-tangent, value, out-tangent) per key, as glTF stores them.
)doc")
      .def(py::init(&MakeChannel), py::arg("target"), py::arg("path"), py::arg("times"), py::arg("values"),
           py::arg("interpolation") = "linear",
           "A channel; shapes are checked here, key times and values when it joins an Animation.")
      .def_property_readonly("target", [](const AnimationChannel& c) { return c.target; })
      .def_property_readonly("path", [](const AnimationChannel& c) { return std::string(ChannelPathName(c.path)); })
      .def_property_readonly("interpolation",
                             [](const AnimationChannel& c) { return LowerInterpolation(c.interpolation); })
      .def_property_readonly("times",
                             [](const AnimationChannel& c) {
                               py::array_t<double> a({static_cast<py::ssize_t>(c.times.size())});
                               std::copy(c.times.begin(), c.times.end(), a.mutable_data());
                               return ReadOnly(a);
                             })
      .def_property_readonly("values",
                             [](const AnimationChannel& c) {
                               const py::ssize_t w = c.path == ChannelPath::kRotation ? 4 : 3;
                               py::array_t<double> a({static_cast<py::ssize_t>(c.values.size()), w});
                               for (size_t k = 0; k < c.values.size(); ++k) {
                                 for (py::ssize_t i = 0; i < w; ++i) a.mutable_data()[k * w + i] = c.values[k][i];
                               }
                               return ReadOnly(a);
                             })
      .def("__repr__", [](const AnimationChannel& c) {
        return "AnimationChannel(target=" + std::to_string(c.target) + ", path='" + ChannelPathName(c.path) +
               "', interpolation='" + LowerInterpolation(c.interpolation) + "', " + std::to_string(c.times.size()) +
               " keys)";
      });

  py::class_<MorphWeightChannel>(m, "MorphWeightChannel", R"doc(
Morph-target weights of one mesh node over time (glTF target path "weights"): N weights per key.

    target: the mesh's node (glTF node index; Mesh.source_node).
    times: (K,) key times, seconds.
    values: (K, N) weights per key, or (3K, N) for 'cubicspline' (in-tangent, value, out-tangent).
    interpolation: 'step', 'linear' or 'cubicspline'.
)doc")
      .def(py::init(&MakeMorphChannel), py::arg("target"), py::arg("times"), py::arg("values"),
           py::arg("interpolation") = "linear", "A channel; key times and values are checked when it joins an Animation.")
      .def_property_readonly("target", [](const MorphWeightChannel& c) { return c.target; })
      .def_property_readonly("num_weights", [](const MorphWeightChannel& c) { return c.num_weights; })
      .def_property_readonly("interpolation", [](const MorphWeightChannel& c) { return LowerInterpolation(c.interpolation); })
      .def_property_readonly("times", [](const MorphWeightChannel& c) {
        return py::array_t<double>(static_cast<py::ssize_t>(c.times.size()), c.times.data());
      })
      .def_property_readonly("values", [](const MorphWeightChannel& c) {
        const py::ssize_t n = std::max(c.num_weights, 1);
        return py::array_t<double>({static_cast<py::ssize_t>(c.values.size()) / n, n}, c.values.data());
      })
      .def("__repr__", [](const MorphWeightChannel& c) {
        return "MorphWeightChannel(target=" + std::to_string(c.target) + ", " + std::to_string(c.num_weights) +
               " weights, " + std::to_string(c.times.size()) + " keys, '" + LowerInterpolation(c.interpolation) + "')";
      });

  py::class_<Animation, std::shared_ptr<Animation>>(m, "Animation", R"doc(
A validated, immutable set of animation channels (glTF semantics), sampled into a Pose.

Channels target joints by source index, so one animation drives every skeleton built from the same file.
Outside its key range a channel holds its first or last value. Times in seconds.
)doc")
      .def(py::init(&MakeAnimation), py::arg("name"), py::arg("channels"),
           py::arg("morph_channels") = std::vector<MorphWeightChannel>{},
           "Validates the channels (ValueError: no keys, times not strictly increasing, a value count that\n"
           "does not match the interpolation, NaN/Inf).")
      .def_static(
          "from_poses",
          [](const Skeleton& s, const py::object& times, std::vector<PyPose> poses, std::string name) {
            CArrayD t = Float64Array(times, "times", {static_cast<py::ssize_t>(poses.size())}, "(N,)");
            std::vector<Pose> cpp(poses.size());
            for (size_t i = 0; i < poses.size(); ++i) {
              cpp[i].local = PoseToCpp(poses[i], s.num_joints(), "poses[" + std::to_string(i) + "]");
            }
            return std::make_shared<Animation>(
                ValueOrThrow(AnimationFromPoses(s, std::span<const double>(t.data(), t.size()), cpp, std::move(name))));
          },
          py::arg("skeleton"), py::arg("times"), py::arg("poses"), py::arg("name") = "animation",
          "A LINEAR animation with one key per pose (N poses at N strictly increasing times, seconds) for\n"
          "every joint's translation, rotation and scale; targets are skeleton.source_indices.")
      .def_property_readonly("name", [](const Animation& a) { return a.name; })
      .def_property_readonly(
          "channels", [](const Animation& a) { return a.channels; }, "The channels (a new list of copies each time).")
      .def_property_readonly(
          "morph_channels", [](const Animation& a) { return a.morph_channels; },
          "The morph-weight channels (a new list of copies each time).")
      .def("sample_morph_weights", &SampleMorph, py::arg("node"), py::arg("t"), py::arg("defaults") = py::none(), R"doc(
The morph weights of a mesh node at time t (seconds), interpolated as glTF says and held outside the
key range: a new (N,) float64 array, or a copy of `defaults` (e.g. mesh.morph_weights; None stays None)
when no channel targets the node.
)doc")
      .def_property_readonly("start_time", &Animation::StartTime, "First key time over all channels, seconds.")
      .def_property_readonly("end_time", &Animation::EndTime, "Last key time over all channels, seconds.")
      .def("sample", &Sample, py::arg("skeleton"), py::arg("t"), py::arg("base") = py::none(), R"doc(
The pose at time t (seconds).

Args:
    skeleton: the skeleton whose joints the channels target (by source index; channels whose target is
        not in it are skipped).
    t: time in seconds (clamped to each channel's key range, as glTF does).
    base: the pose that joints without a channel keep (default: the skeleton's rest pose).

Returns:
    A new Pose: local translations (J, 3), rotations (J, 4) in x, y, z, w order, scales (J, 3).
)doc")
      .def("__repr__", [](const Animation& a) {
        char buf[64];
        std::snprintf(buf, sizeof buf, "%.4g..%.4g s", a.StartTime(), a.EndTime());
        return "Animation('" + a.name + "', " + std::to_string(a.channels.size()) + " channels, " + buf + ")";
      });

  m.def("axis_angle_to_quaternion", &AxisAngleToQuaternion, py::arg("rotvec"), R"doc(
Rotation vectors (unit axis times angle in radians), shape (3,) or (N, 3), to unit quaternions in
x, y, z, w order, shape (4,) or (N, 4) float64.
)doc");
  m.def("quaternion_to_axis_angle", &QuaternionToAxisAngle, py::arg("quaternions"), R"doc(
Quaternions in x, y, z, w order, shape (4,) or (N, 4) (normalised first; zero is a ValueError), to
rotation vectors (axis times angle in radians, angle in [0, pi]), shape (3,) or (N, 3) float64.
)doc");
}

}  // namespace rigsolve::python
