// The Python-side value types that wrap rigsolve's C++ ones, and their conversions.
//
// Immutable C++ objects (Skeleton, Animation) are bound directly, held by std::shared_ptr so that a
// document, a skin and the user share one object. Mutable containers (Pose, the glTF document, its
// meshes and primitives) hold numpy arrays and Python lists instead of C++ vectors, so that
// `doc.meshes[0].primitives[0].positions[3] = (0, 1, 0)` and `doc.meshes.append(mesh)` do what they say
// (pybind11 would otherwise return copies of std::vector members). They are converted to the C++ types
// when a C++ function needs them (writing a .glb, forward kinematics).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "common.h"
#include "rigsolve/ik/ik_rig.h"
#include "rigsolve/io/gltf.h"
#include "rigsolve/rig/pose.h"
#include "rigsolve/rig/skeleton.h"

namespace rigsolve::python {

// Local TRS per joint: translations (J, 3), rotations (J, 4) x y z w, scales (J, 3), float64, each in
// the joint's parent space (model space for a root).
struct PyPose {
  CArrayD translations, rotations, scales;
  py::ssize_t num_joints() const { return translations.shape(0); }
};

PyPose PoseFromCpp(const Pose& pose);
// Checks shapes (num_joints rows; -1: any), finiteness and unit rotations (norm within 1e-3 of 1, then
// normalised); `name` prefixes messages.
std::vector<Transform<double>> PoseToCpp(const PyPose& pose, py::ssize_t num_joints, const std::string& name);
// The same from three loose arrays (scales may be None: ones).
std::vector<Transform<double>> TrsToCpp(const py::object& translations, const py::object& rotations,
                                        const py::object& scales, py::ssize_t num_joints);

// One glTF mesh primitive. Arrays are canonical (C-contiguous, fixed dtypes) once assigned:
// positions (V, 3) float64, normals (V, 3) float64 or None, faces (F, 3) int32 or None (non-indexed),
// joint_indices (V, k) uint16 and joint_weights (V, k) float32, or both None for a static primitive.
// Morph targets: morph_positions / morph_normals (T, V, 3) float64 displacements or None (a target
// without the attribute holds zeros).
struct PyPrimitive {
  py::object positions, normals, faces, joint_indices, joint_weights;
  py::object morph_positions = py::none(), morph_normals = py::none();
  int influence_sets = 0;
  int source_primitive = -1;  // which primitive of the file's glTF mesh (MeshPrimitive::source_primitive)
};

struct PyMesh {
  std::string name;
  int skin = -1;
  py::list primitives;
  py::object morph_weights = py::none();     // (T,) float64 default morph weights, or None (no targets)
  std::vector<std::string> morph_target_names = {};
  int source_node = -1, source_mesh = -1;  // Mesh::source_node / source_mesh
};

struct PySkin {
  std::string name;
  std::shared_ptr<Skeleton> skeleton;
  py::object joint_of_slot;  // (S,) int32
  int source_skin = -1;      // Skin::source_skin
};

struct PyDiagnostic {
  std::string code, message;
};

struct PyDocument {
  py::list skins, meshes, animations, diagnostics;
  int num_static_meshes = 0;
  std::shared_ptr<const GltfSource> source;  // the file read (GltfDocument::source): write_glb edits it
};

// Setters' canonicalisation, shared with the constructors (ValueError / TypeError on bad input).
py::object CanonPositions(const py::object& obj);
py::object CanonNormals(const py::object& obj);
py::object CanonFaces(const py::object& obj);
py::object CanonJointIndices(const py::object& obj);
py::object CanonJointWeights(const py::object& obj);
py::object CanonMorphDisplacements(const py::object& obj, const char* name);  // (T, V, 3) float64 or None
py::object CanonMorphWeights(const py::object& obj);                          // (T,) float64 or None

// An IkRig together with the skeleton it points into (ik_rig.h keeps a raw pointer): held by
// std::shared_ptr, shared by the IK solvers and pose fitters built on it, so the skeleton lives as long.
struct PyIkRig {
  std::shared_ptr<Skeleton> skeleton;
  IkRig rig;
};

PyDocument DocumentFromCpp(GltfDocument&& doc);
GltfDocument DocumentToCpp(const PyDocument& doc);

}  // namespace rigsolve::python
