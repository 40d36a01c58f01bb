"""rigsolve: skinning, forward and inverse kinematics, pose and weight fitting, glTF and OBJ I/O for numpy.

    import numpy as np
    import rigsolve

    doc = rigsolve.read_gltf("CesiumMan.glb")          # or rigsolve.sample_character()
    skeleton = doc.skins[0].skeleton
    prim = doc.meshes[0].primitives[0]
    pose = doc.animations[0].sample(skeleton, 0.5)     # local TRS arrays at t = 0.5 s
    skinning = rigsolve.skinning_matrices(skeleton, pose)        # (J, 4, 4)
    posed = rigsolve.skin_dqs(skinning, prim.positions, prim.joint_indices, prim.joint_weights)  # (V, 3)

Conventions: metres, radians, seconds; right-handed, +Y up (glTF). Quaternions are (..., 4) arrays in
x, y, z, w order (glTF's and Eigen's). Vertices are (V, 3) float64 or float32, faces (F, 3), transforms
(J, 4, 4), weights (V, k) index + (V, k) weight pairs (dense_weights() gives (V, J)). A failed C++
call raises ValueError (bad input) or RuntimeError (anything else) with the C++ message; a wrong dtype
raises TypeError. Long calls release the GIL.

Solvers: IkRig + IkSolver (also solve_ccd, solve_fabrik, two_bone_ik, aim_ik) for inverse kinematics,
PoseFitter for poses from observed meshes (read_obj, read_mesh_sequence) or markers, fit_weights for
skinning weights from observed frames (skinning_matrices_per_frame gives its per-frame skinning) and
fit_transforms for rigid bone transforms with the weights fixed, decompose for bones, weights, bone
transforms and optionally a skeleton from a mesh sequence alone. Their options are keyword arguments
whose defaults come from the C++ option structs (rigsolve.default_options(name)).
"""

from ._rigsolve import (
    SKINNING_METHODS,
    Animation,
    AnimationChannel,
    DecomposeIteration,
    DecomposeProgress,
    DecomposeReport,
    DecomposeResult,
    Diagnostic,
    GltfDocument,
    IkReport,
    IkRig,
    IkSolver,
    IkTarget,
    JointModel,
    Marker,
    Mesh,
    MeshPrimitive,
    MorphWeightChannel,
    Pose,
    PoseFitFrameReport,
    PoseFitProgress,
    PoseFitReport,
    PoseFitter,
    Skeleton,
    Skin,
    SkinnedMeshSet,
    TransformFitReport,
    WeightFitReport,
    aim_ik,
    aim_target,
    apply_morph_targets,
    axis_angle_to_quaternion,
    decompose,
    default_options,
    dense_weights,
    fit_transforms,
    fit_weights,
    forward_kinematics,
    gather_skinned_meshes,
    orientation_target,
    pole_target,
    pose_target,
    position_target,
    quaternion_to_axis_angle,
    read_gltf,
    read_gltf_bytes,
    read_mesh_sequence,
    read_obj,
    rotation_centers,
    sample_character,
    skin,
    skin_blend,
    skin_cor,
    skin_dqs,
    skin_lbs,
    skinning_matrices,
    skinning_matrices_per_frame,
    solve_ccd,
    solve_fabrik,
    sparse_weights,
    two_bone_ik,
    write_glb,
    write_glb_bytes,
    write_obj,
)

__version__ = "@PROJECT_VERSION@"

__all__ = [
    "SKINNING_METHODS",
    "Animation",
    "AnimationChannel",
    "DecomposeIteration",
    "DecomposeProgress",
    "DecomposeReport",
    "DecomposeResult",
    "Diagnostic",
    "GltfDocument",
    "IkReport",
    "IkRig",
    "IkSolver",
    "IkTarget",
    "JointModel",
    "Marker",
    "Mesh",
    "MeshPrimitive",
    "MorphWeightChannel",
    "Pose",
    "PoseFitFrameReport",
    "PoseFitProgress",
    "PoseFitReport",
    "PoseFitter",
    "Skeleton",
    "Skin",
    "SkinnedMeshSet",
    "TransformFitReport",
    "WeightFitReport",
    "aim_ik",
    "aim_target",
    "apply_morph_targets",
    "axis_angle_to_quaternion",
    "decompose",
    "default_options",
    "dense_weights",
    "fit_transforms",
    "fit_weights",
    "forward_kinematics",
    "gather_skinned_meshes",
    "orientation_target",
    "pole_target",
    "pose_target",
    "position_target",
    "quaternion_to_axis_angle",
    "read_gltf",
    "read_gltf_bytes",
    "read_mesh_sequence",
    "read_obj",
    "rotation_centers",
    "sample_character",
    "skin",
    "skin_blend",
    "skin_cor",
    "skin_dqs",
    "skin_lbs",
    "skinning_matrices",
    "skinning_matrices_per_frame",
    "solve_ccd",
    "solve_fabrik",
    "sparse_weights",
    "two_bone_ik",
    "write_glb",
    "write_glb_bytes",
    "write_obj",
]

# Present the public objects as rigsolve.X rather than rigsolve._rigsolve.X (repr, help(), docs).
for _name in __all__:
    try:
        globals()[_name].__module__ = __name__
    except (AttributeError, TypeError):
        pass
del _name
