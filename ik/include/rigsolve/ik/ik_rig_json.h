// IK rig descriptions in JSON (the format is documented, with an example, in docs/ik-rig.md).
//
//   Result<GltfDocument> doc = ReadGltf("CesiumMan.glb");
//   const Skeleton& skeleton = doc->skins[0].skeleton;          // must outlive the rig
//   Result<IkRig> rig = ReadIkRig(skeleton, "cesium_man_rig.json");
//   if (!rig.ok()) { std::cerr << rig.status().message() << "\n"; return 1; }
//
//   {
//     "joints": {
//       "shoulder_l": {"model": "swing_twist", "axis": [0, -1, 0], "twist_min": -80, "twist_max": 80,
//                      "swing_y": 90, "swing_z": 60},
//       "elbow_l": {"model": "hinge", "axis": [0, 0, 1], "min": 0, "max": 150, "stiffness": 0.1}
//     },
//     "effectors": [{"name": "hand_l", "joint": "wrist_l", "offset": [0, -0.08, 0]}]
//   }
//
// Joints are named as in the skeleton; joints the file does not list are locked. Angles are in
// DEGREES (the JointModel fields they fill are radians); axes and offsets are in the joint's rest-local
// frame (offsets in metres, or the skeleton's length unit). The result keeps a pointer to `skeleton`:
// the caller keeps the skeleton alive (and in place) while the rig is used.
//
// IkRigFromJson fails (kInvalidArgument, the message naming the key path, e.g.
// "joints.elbow_l.max: expected a number, got a string") when: the text is not JSON; a key is unknown
// at any level ("comment" is allowed everywhere and ignored); a value has the wrong type or array
// length; a joint or an effector's joint names no skeleton joint; a model is not one of ball, hinge,
// swing_twist, euler, locked; a key belongs to another model (e.g. "swing_y" on a hinge); a required
// key is missing (hinge: axis, min, max; swing_twist: axis, twist_min, twist_max, swing_y, swing_z;
// euler: min, max); and whenever IkRig::Build rejects the description. ReadIkRig also fails with
// kNotFound / kIoError when the file cannot be read, prefixing every message with the path.
#pragma once

#include <string>

#include "rigsolve/ik/ik_rig.h"
#include "rigsolve/rig/skeleton.h"
#include "rigsolve/rig/status.h"

namespace rigsolve {

Result<IkRig> IkRigFromJson(const Skeleton& skeleton, const std::string& json_text);
Result<IkRig> ReadIkRig(const Skeleton& skeleton, const std::string& path);

}  // namespace rigsolve
