# Type stubs for rigsolve (the extension module rigsolve._rigsolve, re-exported by __init__.py).
# Written by hand; tests/python/test_api.py checks that it names exactly what the module exports.
#
# Conventions: metres, radians, seconds; +Y up. Quaternions are (..., 4) arrays in x, y, z, w order.
# Shapes in the docstrings: V vertices, F triangles, J joints, k influences per vertex, K keys.

import os
from typing import Iterable, Literal, Sequence, overload

import numpy as np
import numpy.typing as npt

__version__: str

_Float64 = npt.NDArray[np.float64]
_Float32 = npt.NDArray[np.float32]
_FloatArray = npt.NDArray[np.float64] | npt.NDArray[np.float32]
_Int32 = npt.NDArray[np.int32]
_UInt16 = npt.NDArray[np.uint16]
_Path = str | bytes | os.PathLike[str] | os.PathLike[bytes]
_Method = Literal["lbs", "dqs", "cor", "blend"]

SKINNING_METHODS: tuple[str, str, str, str]
"""('lbs', 'dqs', 'cor', 'blend')."""

# ---- rig ---------------------------------------------------------------------------------------------

class Pose:
    """Local transforms of every joint (skeleton order), each in its parent's space (model space for a root).

    translations (J, 3) metres; rotations (J, 4) unit quaternions in x, y, z, w order; scales (J, 3).
    All float64, C-contiguous; edit in place or assign arrays of the same shape.
    """

    @overload
    def __init__(self, translations: npt.ArrayLike, rotations: npt.ArrayLike, scales: npt.ArrayLike) -> None:
        """Copies (J, 3) translations, (J, 4) rotations (x, y, z, w) and (J, 3) scales."""
    @overload
    def __init__(self, skeleton: Skeleton) -> None:
        """The skeleton's rest pose."""
    @property
    def num_joints(self) -> int: ...
    @property
    def translations(self) -> _Float64:
        """(J, 3) float64: translation in the parent's space, metres."""
    @translations.setter
    def translations(self, value: npt.ArrayLike) -> None: ...
    @property
    def rotations(self) -> _Float64:
        """(J, 4) float64: unit quaternions in x, y, z, w order, relative to the parent."""
    @rotations.setter
    def rotations(self, value: npt.ArrayLike) -> None: ...
    @property
    def scales(self) -> _Float64:
        """(J, 3) float64: per-axis scale."""
    @scales.setter
    def scales(self, value: npt.ArrayLike) -> None: ...
    def copy(self) -> Pose: ...
    def __len__(self) -> int: ...

class Skeleton:
    """An immutable joint hierarchy, stored depth-first (parents before children).

    The constructor reorders its input when needed: source_indices[j] is joint j's row in the
    constructor's arrays (or the glTF node index). Quaternions in x, y, z, w order.
    """

    def __init__(
        self,
        names: Sequence[str],
        parents: npt.ArrayLike,
        translations: npt.ArrayLike | None = None,
        rotations: npt.ArrayLike | None = None,
        scales: npt.ArrayLike | None = None,
        inverse_binds: npt.ArrayLike | None = None,
        source_indices: npt.ArrayLike | None = None,
    ) -> None:
        """names: J names; parents: (J,) ints, -1 for roots; translations (J, 3) metres; rotations (J, 4)
        unit quaternions x, y, z, w; scales (J, 3); inverse_binds (J, 4, 4) (default: bound at the rest
        pose); source_indices (J,). Raises ValueError for invalid hierarchies, names or values."""
    @property
    def num_joints(self) -> int: ...
    def __len__(self) -> int: ...
    @property
    def names(self) -> list[str]: ...
    @property
    def parents(self) -> _Int32:
        """(J,) int32, -1 for roots (read-only)."""
    @property
    def subtree_ends(self) -> _Int32:
        """(J,) int32: one past each joint's last descendant."""
    @property
    def source_indices(self) -> _Int32:
        """(J,) int32: constructor row or glTF node index of each joint."""
    @property
    def rest_translations(self) -> _Float64:
        """(J, 3) float64, parent space, metres."""
    @property
    def rest_rotations(self) -> _Float64:
        """(J, 4) float64 unit quaternions in x, y, z, w order."""
    @property
    def rest_scales(self) -> _Float64:
        """(J, 3) float64."""
    @property
    def inverse_binds(self) -> _Float64:
        """(J, 4, 4) float64: model space -> joint space at bind time."""
    def find_joint(self, name: str) -> int:
        """Index of the joint called name, or -1."""
    def find_source(self, source_index: int) -> int:
        """Index of the joint with this source index, or -1."""
    def rest_pose(self) -> Pose:
        """The rest pose (quaternions x, y, z, w)."""

@overload
def forward_kinematics(skeleton: Skeleton, pose: Pose) -> _Float64:
    """(J, 4, 4) float64 model-space joint matrices of a pose (quaternions x, y, z, w)."""

@overload
def forward_kinematics(
    skeleton: Skeleton, translations: npt.ArrayLike, rotations: npt.ArrayLike, scales: npt.ArrayLike | None = None
) -> _Float64:
    """(J, 4, 4) float64 model-space matrices from (J, 3) translations, (J, 4) x, y, z, w rotations, (J, 3) scales."""

@overload
def skinning_matrices(skeleton: Skeleton, pose: Pose) -> _Float64:
    """(J, 4, 4) float64: forward kinematics @ inverse binds (quaternions x, y, z, w)."""

@overload
def skinning_matrices(skeleton: Skeleton, model: npt.ArrayLike) -> _Float64:
    """(J, 4, 4) float64: model (J, 4, 4) @ inverse binds."""

class AnimationChannel:
    """One keyframed property of one joint (immutable). Rotation values are x, y, z, w quaternions."""

    def __init__(
        self,
        target: int,
        path: Literal["translation", "rotation", "scale"],
        times: npt.ArrayLike,
        values: npt.ArrayLike,
        interpolation: Literal["step", "linear", "cubicspline"] = "linear",
    ) -> None:
        """target: joint source index; times (K,) seconds; values (K, 3) or (K, 4) x, y, z, w ((3K, .) for cubicspline)."""
    @property
    def target(self) -> int: ...
    @property
    def path(self) -> str: ...
    @property
    def interpolation(self) -> str: ...
    @property
    def times(self) -> _Float64:
        """(K,) float64 seconds."""
    @property
    def values(self) -> _Float64:
        """(K, 3) or (K, 4) float64 (rotations x, y, z, w); (3K, .) for cubicspline."""

class Animation:
    """A validated, immutable set of channels targeting joints by source index; times in seconds."""

    def __init__(self, name: str, channels: Sequence[AnimationChannel]) -> None: ...
    @staticmethod
    def from_poses(skeleton: Skeleton, times: npt.ArrayLike, poses: Sequence[Pose], name: str = "animation") -> Animation:
        """A LINEAR animation with one key per pose at (N,) strictly increasing times (seconds)."""
    @property
    def name(self) -> str: ...
    @property
    def channels(self) -> list[AnimationChannel]: ...
    @property
    def start_time(self) -> float: ...
    @property
    def end_time(self) -> float: ...
    def sample(self, skeleton: Skeleton, t: float, base: Pose | None = None) -> Pose:
        """The pose at t seconds (local TRS; quaternions x, y, z, w); untargeted joints keep base (default rest)."""

def axis_angle_to_quaternion(rotvec: npt.ArrayLike) -> _Float64:
    """(3,) or (N, 3) rotation vectors (axis * angle, radians) to (4,) or (N, 4) quaternions in x, y, z, w order."""

def quaternion_to_axis_angle(quaternions: npt.ArrayLike) -> _Float64:
    """(4,) or (N, 4) quaternions in x, y, z, w order to (3,) or (N, 3) rotation vectors (radians)."""

# ---- skin --------------------------------------------------------------------------------------------
# positions / normals / centers: (V, 3) float64 or float32 (the result has the same dtype), bind-time
# model space; joint_indices / joint_weights: (V, k); skinning: (J, 4, 4) from skinning_matrices().

@overload
def skin(
    method: _Method,
    skinning: npt.ArrayLike,
    positions: npt.ArrayLike,
    joint_indices: npt.ArrayLike,
    joint_weights: npt.ArrayLike,
    *,
    normals: None = None,
    centers: npt.ArrayLike | None = None,
    blend: float | npt.ArrayLike = 0.5,
    out: _FloatArray | None = None,
    out_normals: None = None,
    threads: int = 0,
    check_finite: bool = True,
    reference: bool = False,
) -> _FloatArray:
    """(V, 3) posed positions with method 'lbs', 'dqs', 'cor' (needs centers) or 'blend'."""

@overload
def skin(
    method: _Method,
    skinning: npt.ArrayLike,
    positions: npt.ArrayLike,
    joint_indices: npt.ArrayLike,
    joint_weights: npt.ArrayLike,
    *,
    normals: npt.ArrayLike,
    centers: npt.ArrayLike | None = None,
    blend: float | npt.ArrayLike = 0.5,
    out: _FloatArray | None = None,
    out_normals: _FloatArray | None = None,
    threads: int = 0,
    check_finite: bool = True,
    reference: bool = False,
) -> tuple[_FloatArray, _FloatArray]:
    """((V, 3) positions, (V, 3) normals)."""

@overload
def skin_lbs(
    skinning: npt.ArrayLike,
    positions: npt.ArrayLike,
    joint_indices: npt.ArrayLike,
    joint_weights: npt.ArrayLike,
    *,
    normals: None = None,
    out: _FloatArray | None = None,
    out_normals: None = None,
    threads: int = 0,
    check_finite: bool = True,
    reference: bool = False,
) -> _FloatArray:
    """Linear blend skinning: (V, 3) posed positions in model space."""

@overload
def skin_lbs(
    skinning: npt.ArrayLike,
    positions: npt.ArrayLike,
    joint_indices: npt.ArrayLike,
    joint_weights: npt.ArrayLike,
    *,
    normals: npt.ArrayLike,
    out: _FloatArray | None = None,
    out_normals: _FloatArray | None = None,
    threads: int = 0,
    check_finite: bool = True,
    reference: bool = False,
) -> tuple[_FloatArray, _FloatArray]: ...
@overload
def skin_dqs(
    skinning: npt.ArrayLike,
    positions: npt.ArrayLike,
    joint_indices: npt.ArrayLike,
    joint_weights: npt.ArrayLike,
    *,
    normals: None = None,
    out: _FloatArray | None = None,
    out_normals: None = None,
    threads: int = 0,
    check_finite: bool = True,
    reference: bool = False,
) -> _FloatArray:
    """Dual quaternion skinning (signs aligned to the largest weight, normalised): (V, 3) positions."""

@overload
def skin_dqs(
    skinning: npt.ArrayLike,
    positions: npt.ArrayLike,
    joint_indices: npt.ArrayLike,
    joint_weights: npt.ArrayLike,
    *,
    normals: npt.ArrayLike,
    out: _FloatArray | None = None,
    out_normals: _FloatArray | None = None,
    threads: int = 0,
    check_finite: bool = True,
    reference: bool = False,
) -> tuple[_FloatArray, _FloatArray]: ...
@overload
def skin_cor(
    skinning: npt.ArrayLike,
    positions: npt.ArrayLike,
    joint_indices: npt.ArrayLike,
    joint_weights: npt.ArrayLike,
    centers: npt.ArrayLike,
    *,
    normals: None = None,
    out: _FloatArray | None = None,
    out_normals: None = None,
    threads: int = 0,
    check_finite: bool = True,
    reference: bool = False,
) -> _FloatArray:
    """Skinning with optimised centres of rotation ((V, 3) centers from rotation_centers())."""

@overload
def skin_cor(
    skinning: npt.ArrayLike,
    positions: npt.ArrayLike,
    joint_indices: npt.ArrayLike,
    joint_weights: npt.ArrayLike,
    centers: npt.ArrayLike,
    *,
    normals: npt.ArrayLike,
    out: _FloatArray | None = None,
    out_normals: _FloatArray | None = None,
    threads: int = 0,
    check_finite: bool = True,
    reference: bool = False,
) -> tuple[_FloatArray, _FloatArray]: ...
@overload
def skin_blend(
    skinning: npt.ArrayLike,
    positions: npt.ArrayLike,
    joint_indices: npt.ArrayLike,
    joint_weights: npt.ArrayLike,
    blend: float | npt.ArrayLike = 0.5,
    *,
    normals: None = None,
    out: _FloatArray | None = None,
    out_normals: None = None,
    threads: int = 0,
    check_finite: bool = True,
    reference: bool = False,
) -> _FloatArray:
    """(1 - b) LBS + b DQS per vertex, b a number or (V,) factors in [0, 1]."""

@overload
def skin_blend(
    skinning: npt.ArrayLike,
    positions: npt.ArrayLike,
    joint_indices: npt.ArrayLike,
    joint_weights: npt.ArrayLike,
    blend: float | npt.ArrayLike = 0.5,
    *,
    normals: npt.ArrayLike,
    out: _FloatArray | None = None,
    out_normals: _FloatArray | None = None,
    threads: int = 0,
    check_finite: bool = True,
    reference: bool = False,
) -> tuple[_FloatArray, _FloatArray]: ...
def rotation_centers(
    positions: npt.ArrayLike,
    faces: npt.ArrayLike,
    joint_indices: npt.ArrayLike,
    joint_weights: npt.ArrayLike,
    *,
    sigma: float = 0.1,
    min_weight: float = 0.0001,
    threads: int = 0,
) -> _Float64:
    """(V, 3) float64 optimised centres of rotation (Le & Hodgins 2016), bind-time model space."""

def dense_weights(joint_indices: npt.ArrayLike, joint_weights: npt.ArrayLike, num_joints: int) -> _Float64:
    """(V, k) influences to a dense (V, num_joints) float64 matrix."""

def sparse_weights(dense: npt.ArrayLike, max_influences: int = 4, *, normalize: bool = True) -> tuple[_UInt16, _Float32]:
    """A dense (V, J) matrix to the top max_influences (V, k) uint16 indices and float32 weights."""

# ---- io ----------------------------------------------------------------------------------------------

class Diagnostic:
    def __init__(self, code: str, message: str) -> None: ...
    @property
    def code(self) -> str: ...
    @property
    def message(self) -> str: ...

class MeshPrimitive:
    """positions (V, 3) float64; normals (V, 3) float64 | None; faces (F, 3) int32 | None;
    joint_indices (V, k) uint16 | None; joint_weights (V, k) float32 | None. Bind-time model space."""

    def __init__(
        self,
        positions: npt.ArrayLike,
        normals: npt.ArrayLike | None = None,
        faces: npt.ArrayLike | None = None,
        joint_indices: npt.ArrayLike | None = None,
        joint_weights: npt.ArrayLike | None = None,
        influence_sets: int = 0,
    ) -> None: ...
    @property
    def positions(self) -> _Float64: ...
    @positions.setter
    def positions(self, value: npt.ArrayLike) -> None: ...
    @property
    def normals(self) -> _Float64 | None: ...
    @normals.setter
    def normals(self, value: npt.ArrayLike | None) -> None: ...
    @property
    def faces(self) -> _Int32 | None: ...
    @faces.setter
    def faces(self, value: npt.ArrayLike | None) -> None: ...
    @property
    def joint_indices(self) -> _UInt16 | None: ...
    @joint_indices.setter
    def joint_indices(self, value: npt.ArrayLike | None) -> None: ...
    @property
    def joint_weights(self) -> _Float32 | None: ...
    @joint_weights.setter
    def joint_weights(self, value: npt.ArrayLike | None) -> None: ...
    influence_sets: int
    @property
    def num_vertices(self) -> int: ...
    def dense_weights(self, num_joints: int) -> _Float64:
        """(V, num_joints) float64 dense weights."""

class Mesh:
    name: str
    skin: int
    """Index into GltfDocument.skins, or -1 for a static mesh."""
    def __init__(self, name: str = "", skin: int = -1, primitives: Iterable[MeshPrimitive] | None = None) -> None: ...
    @property
    def primitives(self) -> list[MeshPrimitive]: ...
    @primitives.setter
    def primitives(self, value: Iterable[MeshPrimitive]) -> None: ...

class Skin:
    name: str
    def __init__(self, name: str, skeleton: Skeleton, joint_of_slot: npt.ArrayLike | None = None) -> None: ...
    @property
    def skeleton(self) -> Skeleton: ...
    @skeleton.setter
    def skeleton(self, value: Skeleton) -> None: ...
    @property
    def joint_of_slot(self) -> _Int32:
        """(S,) int32: the skeleton joint of each glTF skin.joints slot."""

class GltfDocument:
    num_static_meshes: int
    def __init__(
        self,
        skins: Iterable[Skin] | None = None,
        meshes: Iterable[Mesh] | None = None,
        animations: Iterable[Animation] | None = None,
        diagnostics: Iterable[Diagnostic] | None = None,
    ) -> None: ...
    @property
    def skins(self) -> list[Skin]: ...
    @skins.setter
    def skins(self, value: Iterable[Skin]) -> None: ...
    @property
    def meshes(self) -> list[Mesh]: ...
    @meshes.setter
    def meshes(self, value: Iterable[Mesh]) -> None: ...
    @property
    def animations(self) -> list[Animation]: ...
    @animations.setter
    def animations(self, value: Iterable[Animation]) -> None: ...
    @property
    def diagnostics(self) -> list[Diagnostic]: ...
    @diagnostics.setter
    def diagnostics(self, value: Iterable[Diagnostic]) -> None: ...

def read_gltf(path: _Path, *, max_accessor_elements: int = 67108864) -> GltfDocument:
    """Reads .gltf / .glb (positions in bind-time model space, quaternions x, y, z, w)."""

def read_gltf_bytes(data: bytes, base_dir: str = "", *, max_accessor_elements: int = 67108864) -> GltfDocument: ...
def write_glb(path: _Path, document: GltfDocument, *, influence_sets: int = 1, generator: str = "rigsolve") -> None:
    """Writes a validator-clean .glb (temporary file, then rename)."""

def write_glb_bytes(document: GltfDocument, *, influence_sets: int = 1, generator: str = "rigsolve") -> bytes: ...
def sample_character(
    *,
    num_bones: int = 3,
    length: float = 3.0,
    radius: float = 0.25,
    rings_per_bone: int = 8,
    segments: int = 16,
    bend_radians: float = 1.2,
    num_frames: int = 24,
    fps: float = 24.0,
) -> GltfDocument:
    """A capped cylinder (metres, along +Y) skinned to a chain 'bone_0'..., with a 'bend' animation."""
