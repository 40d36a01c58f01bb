"""rigsolve: skinning, forward kinematics and glTF I/O for numpy.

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

Not bound yet (extension points, see python/src/module.cc): inverse kinematics, pose fitting, weight
fitting and decomposition bind here as each solver lands.
"""

from ._rigsolve import (
    SKINNING_METHODS,
    Animation,
    AnimationChannel,
    Diagnostic,
    GltfDocument,
    Mesh,
    MeshPrimitive,
    Pose,
    Skeleton,
    Skin,
    axis_angle_to_quaternion,
    dense_weights,
    forward_kinematics,
    quaternion_to_axis_angle,
    read_gltf,
    read_gltf_bytes,
    rotation_centers,
    sample_character,
    skin,
    skin_blend,
    skin_cor,
    skin_dqs,
    skin_lbs,
    skinning_matrices,
    sparse_weights,
    write_glb,
    write_glb_bytes,
)

__version__ = "@PROJECT_VERSION@"

__all__ = [
    "SKINNING_METHODS",
    "Animation",
    "AnimationChannel",
    "Diagnostic",
    "GltfDocument",
    "Mesh",
    "MeshPrimitive",
    "Pose",
    "Skeleton",
    "Skin",
    "axis_angle_to_quaternion",
    "dense_weights",
    "forward_kinematics",
    "quaternion_to_axis_angle",
    "read_gltf",
    "read_gltf_bytes",
    "rotation_centers",
    "sample_character",
    "skin",
    "skin_blend",
    "skin_cor",
    "skin_dqs",
    "skin_lbs",
    "skinning_matrices",
    "sparse_weights",
    "write_glb",
    "write_glb_bytes",
]

# Present the public objects as rigsolve.X rather than rigsolve._rigsolve.X (repr, help(), docs).
for _name in __all__:
    try:
        globals()[_name].__module__ = __name__
    except (AttributeError, TypeError):
        pass
del _name
