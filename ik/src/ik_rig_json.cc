#include "rigsolve/ik/ik_rig_json.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <initializer_list>
#include <set>
#include <sstream>
#include <vector>

namespace rigsolve {
namespace {

using Json = nlohmann::json;
constexpr double kDegree = 3.14159265358979323846 / 180.0;

std::string Article(const Json& v) {
  const std::string t = v.type_name();
  return (t == "array" || t == "object") ? "an " + t : "a " + t;
}

Status TypeError(const std::string& key, const std::string& expected, const Json& got) {
  return InvalidArgument(key + ": expected " + expected + ", got " + Article(got));
}

// Rejects keys of `object` (at path `where`) that are not in `allowed`; "comment" is always allowed.
Status CheckKeys(const Json& object, const std::string& where, std::initializer_list<const char*> allowed,
                 const std::string& context = "") {
  for (auto it = object.begin(); it != object.end(); ++it) {
    if (it.key() == "comment") continue;
    bool known = false;
    for (const char* a : allowed) known = known || it.key() == a;
    if (!known) {
      std::string list;
      for (const char* a : allowed) list += std::string(list.empty() ? "" : ", ") + a;
      return InvalidArgument((where.empty() ? "" : where + ".") + it.key() + ": unknown key" + context + " (expected one of: " +
                             list + ", comment)");
    }
  }
  return Status::Ok();
}

Status GetNumber(const Json& v, const std::string& key, double* out) {
  if (!v.is_number()) return TypeError(key, "a number", v);
  *out = v.get<double>();
  if (!std::isfinite(*out)) return InvalidArgument(key + ": not a finite number");
  return Status::Ok();
}

Status GetVector3(const Json& v, const std::string& key, Eigen::Vector3d* out) {
  if (!v.is_array() || v.size() != 3) {
    return v.is_array() ? InvalidArgument(key + ": expected an array of 3 numbers, got " + std::to_string(v.size()) + " elements")
                        : TypeError(key, "an array of 3 numbers", v);
  }
  for (int i = 0; i < 3; ++i) RIGSOLVE_RETURN_IF_ERROR(GetNumber(v[i], key + "[" + std::to_string(i) + "]", &(*out)[i]));
  return Status::Ok();
}

// `key` of `object` into *out (degrees converted to radians when `degrees`); required or optional.
Status NumberField(const Json& object, const std::string& where, const char* key, bool required, bool degrees, double* out) {
  const auto it = object.find(key);
  if (it == object.end()) return required ? InvalidArgument(where + ": missing required key '" + key + "'") : Status::Ok();
  RIGSOLVE_RETURN_IF_ERROR(GetNumber(*it, where + "." + key, out));
  if (degrees) *out *= kDegree;
  return Status::Ok();
}

Status VectorField(const Json& object, const std::string& where, const char* key, bool required, bool degrees,
                   Eigen::Vector3d* out) {
  const auto it = object.find(key);
  if (it == object.end()) return required ? InvalidArgument(where + ": missing required key '" + key + "'") : Status::Ok();
  RIGSOLVE_RETURN_IF_ERROR(GetVector3(*it, where + "." + key, out));
  if (degrees) *out *= kDegree;
  return Status::Ok();
}

Status ParseJoint(const Json& j, const std::string& where, JointModel* m) {
  if (!j.is_object()) return TypeError(where, "an object", j);
  const auto model_it = j.find("model");
  if (model_it == j.end()) return InvalidArgument(where + ": missing required key 'model'");
  if (!model_it->is_string()) return TypeError(where + ".model", "a string", *model_it);
  const std::string model = model_it->get<std::string>();
  const std::string ctx = " for model '" + model + "'";
  if (model == "locked") {
    RIGSOLVE_RETURN_IF_ERROR(CheckKeys(j, where, {"model"}, ctx));
    *m = JointModel::Locked();
    return Status::Ok();
  }
  if (model == "ball") {
    RIGSOLVE_RETURN_IF_ERROR(CheckKeys(j, where, {"model", "stiffness"}, ctx));
    *m = JointModel::Ball();
  } else if (model == "hinge") {
    RIGSOLVE_RETURN_IF_ERROR(CheckKeys(j, where, {"model", "axis", "min", "max", "stiffness"}, ctx));
    m->type = JointType::kHinge;
    RIGSOLVE_RETURN_IF_ERROR(VectorField(j, where, "axis", true, false, &m->axis));
    RIGSOLVE_RETURN_IF_ERROR(NumberField(j, where, "min", true, true, &m->min_angle));
    RIGSOLVE_RETURN_IF_ERROR(NumberField(j, where, "max", true, true, &m->max_angle));
  } else if (model == "swing_twist") {
    RIGSOLVE_RETURN_IF_ERROR(
        CheckKeys(j, where, {"model", "axis", "twist_min", "twist_max", "swing_y", "swing_z", "stiffness"}, ctx));
    m->type = JointType::kSwingTwist;
    RIGSOLVE_RETURN_IF_ERROR(VectorField(j, where, "axis", true, false, &m->axis));
    RIGSOLVE_RETURN_IF_ERROR(NumberField(j, where, "twist_min", true, true, &m->min_angle));
    RIGSOLVE_RETURN_IF_ERROR(NumberField(j, where, "twist_max", true, true, &m->max_angle));
    RIGSOLVE_RETURN_IF_ERROR(NumberField(j, where, "swing_y", true, true, &m->swing_y));
    RIGSOLVE_RETURN_IF_ERROR(NumberField(j, where, "swing_z", true, true, &m->swing_z));
  } else if (model == "euler") {
    RIGSOLVE_RETURN_IF_ERROR(CheckKeys(j, where, {"model", "order", "min", "max", "stiffness"}, ctx));
    m->type = JointType::kEuler;
    if (const auto it = j.find("order"); it != j.end()) {
      if (!it->is_string()) return TypeError(where + ".order", "a string", *it);
      m->euler_order = it->get<std::string>();
    }
    RIGSOLVE_RETURN_IF_ERROR(VectorField(j, where, "min", true, true, &m->euler_min));
    RIGSOLVE_RETURN_IF_ERROR(VectorField(j, where, "max", true, true, &m->euler_max));
  } else {
    return InvalidArgument(where + ".model: unknown model '" + model + "' (expected ball, hinge, swing_twist, euler or locked)");
  }
  RIGSOLVE_RETURN_IF_ERROR(NumberField(j, where, "stiffness", false, false, &m->stiffness));
  // Ranges, named by key and in the file's degrees (IkRig::Build checks them again, in radians).
  auto range = [&](const char* lo_key, const char* hi_key, double lo, double hi) {
    if (lo <= hi) return Status::Ok();
    char text[128];
    std::snprintf(text, sizeof text, ": %s (%g) > %s (%g)", lo_key, lo / kDegree, hi_key, hi / kDegree);
    return InvalidArgument(where + text);
  };
  if (m->type == JointType::kHinge) RIGSOLVE_RETURN_IF_ERROR(range("min", "max", m->min_angle, m->max_angle));
  if (m->type == JointType::kSwingTwist) {
    RIGSOLVE_RETURN_IF_ERROR(range("twist_min", "twist_max", m->min_angle, m->max_angle));
    for (const auto& [key, v] : {std::pair<const char*, double>{"swing_y", m->swing_y}, {"swing_z", m->swing_z}}) {
      if (!(v > 0 && v < 180 * kDegree)) return InvalidArgument(where + "." + key + ": a swing half-angle must be in (0, 180) degrees");
    }
  }
  if (m->type == JointType::kEuler) {
    for (int a = 0; a < 3; ++a) {
      const std::string lo = "min[" + std::to_string(a) + "]", hi = "max[" + std::to_string(a) + "]";
      RIGSOLVE_RETURN_IF_ERROR(range(lo.c_str(), hi.c_str(), m->euler_min[a], m->euler_max[a]));
    }
  }
  // Axes are normalised by IkRig::Build, which rejects zero ones; say which key is at fault here.
  if ((m->type == JointType::kHinge || m->type == JointType::kSwingTwist) && m->axis.norm() < 1e-9) {
    return InvalidArgument(where + ".axis: the axis is zero");
  }
  return Status::Ok();
}

Status ParseEffector(const Json& e, const std::string& where, const Skeleton& skeleton, Effector* out) {
  if (!e.is_object()) return TypeError(where, "an object", e);
  RIGSOLVE_RETURN_IF_ERROR(CheckKeys(e, where, {"name", "joint", "offset"}));
  for (const char* key : {"name", "joint"}) {
    const auto it = e.find(key);
    if (it == e.end()) return InvalidArgument(where + ": missing required key '" + key + "'");
    if (!it->is_string()) return TypeError(where + "." + key, "a string", *it);
  }
  out->name = e["name"].get<std::string>();
  const std::string joint = e["joint"].get<std::string>();
  out->joint = skeleton.FindJoint(joint);
  if (out->joint < 0) return InvalidArgument(where + ".joint: no joint named '" + joint + "' in the skeleton");
  return VectorField(e, where, "offset", false, false, &out->offset);
}

// Parses, rejecting repeated keys in any object (nlohmann would silently keep the last one).
Result<Json> ParseStrict(const std::string& text) {
  std::vector<std::set<std::string>> keys;  // one set per open object
  std::string duplicate;
  auto callback = [&](int /*depth*/, Json::parse_event_t event, Json& parsed) {
    switch (event) {
      case Json::parse_event_t::object_start: keys.emplace_back(); break;
      case Json::parse_event_t::object_end: if (!keys.empty()) keys.pop_back(); break;
      case Json::parse_event_t::key:
        if (!keys.empty() && !keys.back().insert(parsed.get<std::string>()).second && duplicate.empty()) {
          duplicate = parsed.get<std::string>();
        }
        break;
      default: break;
    }
    return true;
  };
  try {
    Json j = Json::parse(text, callback, /*allow_exceptions=*/true, /*ignore_comments=*/false);
    if (!duplicate.empty()) return InvalidArgument("key '" + duplicate + "' appears twice in one object");
    return j;
  } catch (const Json::exception& e) {
    return InvalidArgument(std::string("not valid JSON: ") + e.what());
  }
}

}  // namespace

Result<IkRig> IkRigFromJson(const Skeleton& skeleton, const std::string& json_text) {
  Result<Json> parsed = ParseStrict(json_text);
  if (!parsed.ok()) return parsed.status();
  const Json& root = *parsed;
  if (!root.is_object()) return TypeError("(top level)", "an object", root);
  RIGSOLVE_RETURN_IF_ERROR(CheckKeys(root, "", {"joints", "effectors", "root_translates", "translation_joint"}));

  IkRigDesc desc = IkRigDesc::AllLocked(skeleton);
  if (const auto it = root.find("joints"); it != root.end()) {
    if (!it->is_object()) return TypeError("joints", "an object (joint name -> model)", *it);
    for (auto j = it->begin(); j != it->end(); ++j) {
      const std::string where = "joints." + j.key();
      const int index = skeleton.FindJoint(j.key());
      if (index < 0) return InvalidArgument(where + ": no joint named '" + j.key() + "' in the skeleton");
      RIGSOLVE_RETURN_IF_ERROR(ParseJoint(j.value(), where, &desc.joints[index]));
    }
  }
  if (const auto it = root.find("root_translates"); it != root.end()) {
    if (!it->is_boolean()) return TypeError("root_translates", "a boolean", *it);
    desc.root_translates = it->get<bool>();
  }
  if (const auto it = root.find("translation_joint"); it != root.end()) {
    if (!it->is_string()) return TypeError("translation_joint", "a string", *it);
    desc.translation_joint = skeleton.FindJoint(it->get<std::string>());
    if (desc.translation_joint < 0) {
      return InvalidArgument("translation_joint: no joint named '" + it->get<std::string>() + "' in the skeleton");
    }
  }
  if (const auto it = root.find("effectors"); it != root.end()) {
    if (!it->is_array()) return TypeError("effectors", "an array", *it);
    for (size_t i = 0; i < it->size(); ++i) {
      Effector e;
      RIGSOLVE_RETURN_IF_ERROR(ParseEffector((*it)[i], "effectors[" + std::to_string(i) + "]", skeleton, &e));
      desc.effectors.push_back(std::move(e));
    }
  }
  return IkRig::Build(skeleton, std::move(desc));
}

Result<IkRig> ReadIkRig(const Skeleton& skeleton, const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFound(path + ": cannot open the rig file");
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return IoError(path + ": read failed");
  Result<IkRig> rig = IkRigFromJson(skeleton, text.str());
  if (!rig.ok()) return rig.status().WithContext(path);
  return rig;
}

}  // namespace rigsolve
