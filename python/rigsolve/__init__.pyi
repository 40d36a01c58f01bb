# Type stubs for rigsolve (the extension module rigsolve._rigsolve, re-exported by __init__.py).
# Written by hand; tests/python/test_api.py checks that it names exactly what the module exports.
#
# Conventions: metres, radians, seconds; +Y up. Quaternions are (..., 4) arrays in x, y, z, w order.
# Shapes in the docstrings: V vertices, F triangles (or frames), J joints, k influences per vertex, K keys,
# P IK parameters, N targets, M markers. Solver keyword defaults are the C++ option structs' (checked
# against rigsolve.default_options by tests/python/test_api.py).

import os
from typing import Any, Callable, Iterable, Literal, Mapping, Protocol, Sequence, TypedDict, overload

from typing_extensions import Unpack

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

class MorphWeightChannel:
    """Morph-target weights of one mesh node over time (glTF path "weights"), N weights per key (immutable)."""

    def __init__(
        self,
        target: int,
        times: npt.ArrayLike,
        values: npt.ArrayLike,
        interpolation: Literal["step", "linear", "cubicspline"] = "linear",
    ) -> None:
        """target: the mesh's node (Mesh.source_node); times (K,) seconds; values (K, N) ((3K, N) for cubicspline)."""
    @property
    def target(self) -> int: ...
    @property
    def num_weights(self) -> int: ...
    @property
    def interpolation(self) -> str: ...
    @property
    def times(self) -> _Float64: ...
    @property
    def values(self) -> _Float64:
        """(K, N) float64 weights per key; (3K, N) for cubicspline."""

class Animation:
    """A validated, immutable set of channels targeting joints by source index; times in seconds."""

    def __init__(
        self, name: str, channels: Sequence[AnimationChannel], morph_channels: Sequence[MorphWeightChannel] = ...
    ) -> None: ...
    @staticmethod
    def from_poses(skeleton: Skeleton, times: npt.ArrayLike, poses: Sequence[Pose], name: str = "animation") -> Animation:
        """A LINEAR animation with one key per pose at (N,) strictly increasing times (seconds)."""
    @property
    def name(self) -> str: ...
    @property
    def channels(self) -> list[AnimationChannel]: ...
    @property
    def morph_channels(self) -> list[MorphWeightChannel]: ...
    def sample_morph_weights(self, node: int, t: float, defaults: npt.ArrayLike | None = None) -> _Float64 | None:
        """(N,) morph weights of a mesh node at t seconds; a copy of defaults (or None) when no channel targets it."""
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

class _SkinOptions(TypedDict, total=False):
    """Keywords every skinning function takes: out (an array of the result's dtype and shape, written in
    place; default None: a new array), threads (default 0: automatic), check_finite (default True),
    reference (default False: the batch kernels; True: the double-precision reference loop)."""

    out: _FloatArray | None
    threads: int
    check_finite: bool
    reference: bool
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
    morph_positions: npt.ArrayLike | None = None,
    morph_normals: npt.ArrayLike | None = None,
    morph_weights: npt.ArrayLike | None = None,
    out_normals: None = None,
    **options: Unpack[_SkinOptions],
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
    morph_positions: npt.ArrayLike | None = None,
    morph_normals: npt.ArrayLike | None = None,
    morph_weights: npt.ArrayLike | None = None,
    out_normals: _FloatArray | None = None,
    **options: Unpack[_SkinOptions],
) -> tuple[_FloatArray, _FloatArray]:
    """((V, 3) positions, (V, 3) normals)."""

class _LbsOrDqs(Protocol):
    """skin_lbs / skin_dqs: (V, 3) posed positions, or ((V, 3) positions, (V, 3) normals) with normals."""

    @overload
    def __call__(
        self,
        skinning: npt.ArrayLike,
        positions: npt.ArrayLike,
        joint_indices: npt.ArrayLike,
        joint_weights: npt.ArrayLike,
        *,
        normals: None = None,
        out_normals: None = None,
        **options: Unpack[_SkinOptions],
    ) -> _FloatArray: ...
    @overload
    def __call__(
        self,
        skinning: npt.ArrayLike,
        positions: npt.ArrayLike,
        joint_indices: npt.ArrayLike,
        joint_weights: npt.ArrayLike,
        *,
        normals: npt.ArrayLike,
        out_normals: _FloatArray | None = None,
        **options: Unpack[_SkinOptions],
    ) -> tuple[_FloatArray, _FloatArray]: ...

skin_lbs: _LbsOrDqs
"""Linear blend skinning: (V, 3) posed positions in model space."""
skin_dqs: _LbsOrDqs
"""Dual quaternion skinning (signs aligned to the largest weight, normalised): (V, 3) positions."""

@overload
def skin_cor(
    skinning: npt.ArrayLike,
    positions: npt.ArrayLike,
    joint_indices: npt.ArrayLike,
    joint_weights: npt.ArrayLike,
    centers: npt.ArrayLike,
    *,
    normals: None = None,
    out_normals: None = None,
    **options: Unpack[_SkinOptions],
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
    out_normals: _FloatArray | None = None,
    **options: Unpack[_SkinOptions],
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
    out_normals: None = None,
    **options: Unpack[_SkinOptions],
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
    out_normals: _FloatArray | None = None,
    **options: Unpack[_SkinOptions],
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

def apply_morph_targets(base: npt.ArrayLike, displacements: npt.ArrayLike, weights: npt.ArrayLike) -> _FloatArray:
    """base (V, 3) + sum_t weights[t] * displacements[t] ((T, V, 3)); the result has base's dtype."""

class MeshPrimitive:
    """positions (V, 3) float64; normals (V, 3) float64 | None; faces (F, 3) int32 | None;
    joint_indices (V, k) uint16 | None; joint_weights (V, k) float32 | None. Bind-time model space.
    morph_positions / morph_normals: (T, V, 3) float64 morph-target displacements | None."""

    def __init__(
        self,
        positions: npt.ArrayLike,
        normals: npt.ArrayLike | None = None,
        faces: npt.ArrayLike | None = None,
        joint_indices: npt.ArrayLike | None = None,
        joint_weights: npt.ArrayLike | None = None,
        influence_sets: int = 0,
        *,
        morph_positions: npt.ArrayLike | None = None,
        morph_normals: npt.ArrayLike | None = None,
    ) -> None: ...
    @property
    def morph_positions(self) -> _Float64 | None: ...
    @morph_positions.setter
    def morph_positions(self, value: npt.ArrayLike | None) -> None: ...
    @property
    def morph_normals(self) -> _Float64 | None: ...
    @morph_normals.setter
    def morph_normals(self, value: npt.ArrayLike | None) -> None: ...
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
    def __init__(
        self,
        name: str = "",
        skin: int = -1,
        primitives: Iterable[MeshPrimitive] | None = None,
        *,
        morph_weights: npt.ArrayLike | None = None,
        morph_target_names: Sequence[str] = ...,
    ) -> None: ...
    @property
    def morph_weights(self) -> _Float64 | None:
        """(T,) default morph weights (node's, else mesh's, else zeros), or None without targets."""
    @morph_weights.setter
    def morph_weights(self, value: npt.ArrayLike | None) -> None: ...
    morph_target_names: list[str]
    @property
    def source_node(self) -> int:
        """The glTF node read from (the target of its weights channels), or -1."""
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

# ---- OBJ and mesh sequences ----------------------------------------------------------------------------

def read_obj(
    path: _Path, *, max_vertices: int = 50000000, max_triangles: int = 50000000
) -> tuple[_Float64, _Int32]:
    """((V, 3) float64 positions in the file's space, (F, 3) int32 0-based triangles, polygons fanned)."""

def write_obj(
    path: _Path,
    positions: npt.ArrayLike,
    faces: npt.ArrayLike | None = None,
    *,
    precision: Literal["float", "exact"] = "float",
    comment: str = "",
) -> None:
    """Writes (V, 3) positions and (F, 3) 0-based triangles (temporary file, then rename)."""

def read_mesh_sequence(
    pattern: str, expected_vertices: int = -1, *, max_vertices: int = 50000000, max_triangles: int = 50000000
) -> tuple[list[str], _Float64, _Int32]:
    """(files in natural order, (F, V, 3) float64 frames, the first frame's (T, 3) int32 triangles)."""

class SkinnedMeshSet:
    """One skin's primitives as one mesh: rest (V, 3), joint_indices (V, k) uint16, joint_weights (V, k)
    float32, faces (F, 3) int32, in the vertex order of `rigsolve pose -o` frames."""

    @property
    def rest(self) -> _Float64: ...
    @property
    def joint_indices(self) -> _UInt16: ...
    @property
    def joint_weights(self) -> _Float32: ...
    @property
    def faces(self) -> _Int32: ...
    @property
    def parts(self) -> list[dict[str, int]]:
        """{mesh, primitive, first_vertex, num_vertices, document_first_vertex} per primitive."""
    @property
    def document_vertices(self) -> int: ...
    @property
    def morph_positions(self) -> _Float64:
        """(T, V, 3) every gathered mesh's morph targets, zero outside its rows."""
    @property
    def morph_weights(self) -> _Float64:
        """(T,) their default weights."""

def gather_skinned_meshes(document: GltfDocument, skin: int = 0) -> SkinnedMeshSet: ...

# ---- Solver options ------------------------------------------------------------------------------------

def default_options(
    name: Literal["ik_solver", "ccd", "fabrik", "pose_fit", "weight_fit", "transform_fit"]
) -> dict[str, Any]:
    """The keyword options of a solver and their defaults, read from its default-constructed C++ struct."""

# ---- ik ------------------------------------------------------------------------------------------------
# Angles in radians (JointModel) or degrees (IkRig.from_dict / from_json / read: docs/ik-rig.md).
# Targets, poles and aim points are model space, metres; quaternions (4,) x, y, z, w.

_Joint = int | str

class JointModel:
    """How one joint moves relative to its rest rotation, with exact limits (radians, rest-local axes)."""

    @staticmethod
    def locked() -> JointModel: ...
    @staticmethod
    def ball(*, stiffness: float = 0.0) -> JointModel: ...
    @staticmethod
    def hinge(axis: npt.ArrayLike, min_angle: float, max_angle: float, *, stiffness: float = 0.0) -> JointModel: ...
    @staticmethod
    def swing_twist(
        axis: npt.ArrayLike, twist_min: float, twist_max: float, swing_y: float, swing_z: float, *, stiffness: float = 0.0
    ) -> JointModel: ...
    @staticmethod
    def euler(order: str, min: npt.ArrayLike, max: npt.ArrayLike, *, stiffness: float = 0.0) -> JointModel: ...
    @property
    def type(self) -> Literal["locked", "hinge", "euler", "ball", "swing_twist"]: ...
    @property
    def axis(self) -> _Float64: ...
    @property
    def min_angle(self) -> float: ...
    @property
    def max_angle(self) -> float: ...
    @property
    def swing_y(self) -> float: ...
    @property
    def swing_z(self) -> float: ...
    @property
    def euler_order(self) -> str: ...
    @property
    def euler_min(self) -> _Float64: ...
    @property
    def euler_max(self) -> _Float64: ...
    @property
    def stiffness(self) -> float: ...
    @property
    def num_params(self) -> int: ...

class IkTarget:
    """One IK goal (model space): type, effector (index or name), position (3,), orientation (4,) x, y, z, w,
    axis / up (3,) in the joint frame, pole (3,), weight. Values may change between solves."""

    @property
    def type(self) -> Literal["position", "orientation", "pose", "aim", "pole"]: ...
    @property
    def effector(self) -> int | str: ...
    position: _Float64
    orientation: _Float64
    axis: _Float64
    up: _Float64
    pole: _Float64
    weight: float

def position_target(effector: int | str, position: npt.ArrayLike, *, weight: float = 1.0) -> IkTarget: ...
def orientation_target(effector: int | str, orientation: npt.ArrayLike, *, weight: float = 1.0) -> IkTarget:
    """orientation: (4,) unit quaternion in x, y, z, w order."""

def pose_target(
    effector: int | str, position: npt.ArrayLike, orientation: npt.ArrayLike, *, weight: float = 1.0
) -> IkTarget: ...
def aim_target(
    effector: int | str,
    axis: npt.ArrayLike,
    at: npt.ArrayLike,
    *,
    up: npt.ArrayLike | None = None,
    pole: npt.ArrayLike | None = None,
    weight: float = 1.0,
) -> IkTarget: ...
def pole_target(effector: int | str, pole: npt.ArrayLike, *, weight: float = 1.0) -> IkTarget: ...

class IkReport:
    """status, message, (N,) position_errors (m) and orientation_errors (rad), maxima, iterations, restarts, time_us."""

    @property
    def status(self) -> Literal["converged", "unreachable_best_effort", "budget_exhausted"]: ...
    @property
    def ok(self) -> bool: ...
    @property
    def message(self) -> str: ...
    @property
    def position_errors(self) -> _Float64: ...
    @property
    def orientation_errors(self) -> _Float64: ...
    @property
    def max_position_error(self) -> float: ...
    @property
    def max_orientation_error(self) -> float: ...
    @property
    def iterations(self) -> int: ...
    @property
    def restarts(self) -> int: ...
    @property
    def time_us(self) -> float: ...

class IkRig:
    """Free joints (JointModel, limits), the translating joint and named effectors on a skeleton."""

    def __init__(
        self,
        skeleton: Skeleton,
        joints: Mapping[_Joint, JointModel] | None = None,
        effectors: Sequence[tuple[str, _Joint] | tuple[str, _Joint, npt.ArrayLike]] | None = None,
        *,
        root_translates: bool = False,
        translation_joint: _Joint = 0,
    ) -> None: ...
    @staticmethod
    def from_json(skeleton: Skeleton, text: str) -> IkRig:
        """docs/ik-rig.md's JSON (angles in degrees)."""
    @staticmethod
    def from_dict(skeleton: Skeleton, description: Mapping[str, Any]) -> IkRig:
        """The JSON schema as a dict (angles in degrees)."""
    @staticmethod
    def read(skeleton: Skeleton, path: _Path) -> IkRig: ...
    @property
    def skeleton(self) -> Skeleton: ...
    @property
    def num_params(self) -> int: ...
    @property
    def num_effectors(self) -> int: ...
    @property
    def effector_names(self) -> list[str]: ...
    def effector(self, effector: int | str) -> tuple[str, int, _Float64]: ...
    def find_effector(self, name: str) -> int: ...
    def joint(self, joint: _Joint) -> JointModel: ...
    @property
    def root_translates(self) -> bool: ...
    @property
    def translated_root(self) -> int: ...
    @property
    def param_offsets(self) -> _Int32: ...
    @property
    def translation_offset(self) -> int: ...
    @property
    def lower_bounds(self) -> _Float64: ...
    @property
    def upper_bounds(self) -> _Float64: ...
    def rest_params(self) -> _Float64: ...
    def mid_range_params(self) -> _Float64: ...
    def params_to_pose(self, params: npt.ArrayLike, base: Pose | None = None) -> Pose:
        """(P,) parameters to a Pose (quaternions x, y, z, w); other values from base (default rest)."""
    def pose_to_params(self, pose: Pose) -> _Float64: ...
    def pose_within_limits(self, pose: Pose, tolerance: float = 1e-09) -> bool: ...
    def evaluate(self, targets: Sequence[IkTarget], pose: Pose) -> IkReport: ...

class _IkSolverOptions(TypedDict, total=False):
    backend: Literal["builtin", "ceres"]
    start: Literal["pose", "rest", "mid-range"]
    max_iterations: int
    max_time_us: float
    max_restarts: int
    max_iterations_per_attempt: int
    seed: int
    align_root: bool
    position_tolerance: float
    orientation_tolerance: float
    rest_weight: float
    previous_weight: float
    polish: bool
    limit_avoidance_rate: float
    limit_avoidance_margin: float
    null_space_avoidance: float
    null_space_avoidance_step: float
    max_joint_step: float
    initial_trust_region_radius: float
    warm_start_trust_region_radius: float
    min_relative_decrease: float
    function_tolerance: float
    gradient_tolerance: float
    parameter_tolerance: float
    stall_iterations: int
    stall_relative_decrease: float

class IkSolver:
    """Bounded Levenberg-Marquardt over every target at once; built for a rig and a target layout.

    backend: "builtin" (rigsolve's own solver, the default: no allocation per solve) or "ceres" (Ceres,
    a reused ceres::Problem); "projected_lm", the old name of "builtin", raises ValueError.
    """

    def __init__(
        self,
        rig: IkRig,
        targets: Sequence[IkTarget],
        *,
        backend: Literal["builtin", "ceres"] = "builtin",
        start: Literal["pose", "rest", "mid-range"] = "pose",
        max_iterations: int = 100,
        max_time_us: float = 0.0,
        max_restarts: int = 0,
        max_iterations_per_attempt: int = 40,
        seed: int = 0,
        align_root: bool = True,
        position_tolerance: float = 1e-06,
        orientation_tolerance: float = 1e-05,
        rest_weight: float = 0.0,
        previous_weight: float = 0.0,
        polish: bool = True,
        limit_avoidance_rate: float = 0.02,
        limit_avoidance_margin: float = 0.6,
        null_space_avoidance: float = 0.0,
        null_space_avoidance_step: float = 0.02,
        max_joint_step: float = 0.0,
        initial_trust_region_radius: float = 1.0,
        warm_start_trust_region_radius: float = 10000.0,
        min_relative_decrease: float = 0.001,
        function_tolerance: float = 1e-06,
        gradient_tolerance: float = 1e-10,
        parameter_tolerance: float = 1e-08,
        stall_iterations: int = 10,
        stall_relative_decrease: float = 0.001,
    ) -> None: ...
    def solve(self, targets: Sequence[IkTarget], pose: Pose | None = None) -> tuple[Pose, IkReport]:
        """(new Pose, report); quaternions x, y, z, w. Releases the GIL."""
    @property
    def options(self) -> dict[str, Any]: ...
    def set_options(self, **options: Unpack[_IkSolverOptions]) -> None: ...
    @property
    def rig(self) -> IkRig: ...
    @property
    def num_residuals(self) -> int: ...

def solve_ccd(
    rig: IkRig,
    targets: Sequence[IkTarget],
    pose: Pose | None = None,
    *,
    max_iterations: int = 200,
    max_time_us: float = 0.0,
    position_tolerance: float = 1e-05,
    orientation_tolerance: float = 0.0001,
    stall_iterations: int = 10,
    min_relative_improvement: float = 0.0001,
    max_step_angle: float = 3.141592653589793,
) -> tuple[Pose, IkReport]:
    """Cyclic coordinate descent: position / orientation / pose targets. (new Pose, report)."""

def solve_fabrik(
    rig: IkRig,
    targets: Sequence[IkTarget],
    pose: Pose | None = None,
    *,
    max_iterations: int = 200,
    max_time_us: float = 0.0,
    position_tolerance: float = 1e-05,
    orientation_tolerance: float = 0.0001,
    stall_iterations: int = 10,
    min_relative_improvement: float = 0.0001,
    chain_root: int = -1,
) -> tuple[Pose, IkReport]:
    """FABRIK: position targets on chains. (new Pose, report)."""

def two_bone_ik(
    skeleton: Skeleton,
    pose: Pose,
    start: _Joint,
    mid: _Joint,
    end: _Joint,
    target: npt.ArrayLike,
    *,
    pole_vector: npt.ArrayLike = (0.0, 1.0, 0.0),
    mid_axis: npt.ArrayLike = (0.0, 0.0, 1.0),
    end_offset: npt.ArrayLike = (0.0, 0.0, 0.0),
    twist_angle: float = 0.0,
    soften: float = 0.0,
    weight: float = 1.0,
) -> tuple[Pose, bool]:
    """Analytic two-bone IK: (new Pose, reached)."""

def aim_ik(
    skeleton: Skeleton,
    pose: Pose,
    joint: _Joint,
    target: npt.ArrayLike,
    *,
    forward: npt.ArrayLike = (0.0, 0.0, 1.0),
    up: npt.ArrayLike | None = (0.0, 1.0, 0.0),
    pole_vector: npt.ArrayLike = (0.0, 1.0, 0.0),
    offset: npt.ArrayLike = (0.0, 0.0, 0.0),
    twist_angle: float = 0.0,
    weight: float = 1.0,
) -> tuple[Pose, bool]:
    """Analytic aim (look-at) IK: (new Pose, reached)."""

# ---- fitting: pose fit ---------------------------------------------------------------------------------

class Marker:
    """A point on a joint (on_joint) or on the skin (on_surface) for PoseFitter.for_markers."""

    @staticmethod
    def on_joint(name: str, joint: _Joint, offset: npt.ArrayLike = (0.0, 0.0, 0.0)) -> Marker: ...
    @staticmethod
    def on_surface(name: str, vertices: Sequence[int], barycentric: npt.ArrayLike | None = None) -> Marker: ...
    @property
    def name(self) -> str: ...
    @property
    def kind(self) -> Literal["joint", "surface"]: ...
    @property
    def joint(self) -> _Joint | None: ...
    @property
    def offset(self) -> _Float64: ...
    @property
    def vertices(self) -> list[int]: ...

class PoseFitProgress:
    """Passed to the progress callback after every iteration."""

    frame: int
    frames_done: int
    num_frames: int
    iteration: int
    cost: float

_FitStatus = Literal["converged", "budget_exhausted", "stopped", "failed"]

class PoseFitFrameReport:
    @property
    def status(self) -> _FitStatus: ...
    observed: int
    rmse: float
    max_error: float
    rmse_relative: float
    max_error_relative: float
    initial_rmse: float
    cost: float
    iterations: int
    time_ms: float
    ceres_termination: str
    ceres_report: str

class PoseFitReport:
    """Per frame: frames and (F,) arrays; overall: status, message, time_ms, diagonal (metres), backend."""

    @property
    def frames(self) -> list[PoseFitFrameReport]: ...
    @property
    def status(self) -> _FitStatus: ...
    @property
    def message(self) -> str: ...
    @property
    def time_ms(self) -> float: ...
    @property
    def diagonal(self) -> float: ...
    @property
    def backend(self) -> Literal["builtin", "ceres"]: ...
    @property
    def max_rmse_relative(self) -> float: ...
    @property
    def frame_status(self) -> list[str]: ...
    @property
    def rmse(self) -> _Float64: ...
    @property
    def max_error(self) -> _Float64: ...
    @property
    def rmse_relative(self) -> _Float64: ...
    @property
    def max_error_relative(self) -> _Float64: ...
    @property
    def initial_rmse(self) -> _Float64: ...
    @property
    def iterations(self) -> _Int32: ...
    @property
    def frame_time_ms(self) -> _Float64: ...

_Progress = Callable[[PoseFitProgress], bool | None]

class _PoseFitOptions(TypedDict, total=False):
    method: Literal["lbs", "dqs"]
    loss: str
    backend: Literal["builtin", "ceres"]
    fit_translations: bool
    fit_scale: bool
    nan_is_missing: bool
    rest_weight: float
    smoothness_weight: float
    window: int
    max_iterations: int
    function_tolerance: float
    gradient_tolerance: float
    parameter_tolerance: float
    initial_trust_region_radius: float
    warm_start_trust_region_radius: float
    threads: int
    confidence: npt.ArrayLike | None
    rig: IkRig | None
    progress: _Progress | None

class PoseFitter:
    """Poses from observed meshes through LBS / DQS (rest (V, 3), joint_indices / joint_weights (V, k))."""

    def __init__(
        self,
        skeleton: Skeleton,
        rest: npt.ArrayLike,
        joint_indices: npt.ArrayLike,
        joint_weights: npt.ArrayLike,
        *,
        method: Literal["lbs", "dqs"] = "lbs",
        loss: str = "none",
        backend: Literal["builtin", "ceres"] = "builtin",
        fit_translations: bool = False,
        fit_scale: bool = False,
        nan_is_missing: bool = False,
        rest_weight: float = 0.0,
        smoothness_weight: float = 0.0,
        window: int = 1,
        max_iterations: int = 50,
        function_tolerance: float = 1e-12,
        gradient_tolerance: float = 1e-14,
        parameter_tolerance: float = 1e-12,
        initial_trust_region_radius: float = 1.0,
        warm_start_trust_region_radius: float = 10000.0,
        threads: int = 1,
        confidence: npt.ArrayLike | None = None,
        rig: IkRig | None = None,
        progress: _Progress | None = None,
        morph_positions: npt.ArrayLike | None = None,
        morph_weights: npt.ArrayLike | None = None,
    ) -> None: ...
    @staticmethod
    def for_markers(
        skeleton: Skeleton,
        rest: npt.ArrayLike,
        joint_indices: npt.ArrayLike,
        joint_weights: npt.ArrayLike,
        markers: Sequence[Marker],
        **options: Unpack[_PoseFitOptions],
    ) -> PoseFitter:
        """Observations are M markers: frames (F, M, 3), NaN rows missing."""
    def fit(
        self, frames: npt.ArrayLike | Sequence[npt.ArrayLike], poses: Sequence[Pose] | None = None, *,
        progress: _Progress | None = ...
    ) -> tuple[list[Pose], PoseFitReport]:
        """frames (F, V, 3) or F (V, 3) arrays -> (F new Poses, quaternions x, y, z, w; report). Releases the GIL;
        Ctrl-C raises KeyboardInterrupt after the current iteration."""
    @property
    def num_observations(self) -> int: ...
    @property
    def num_params(self) -> int: ...
    @property
    def diagonal(self) -> float: ...
    @property
    def skeleton(self) -> Skeleton: ...

# ---- fitting: weights and transforms -------------------------------------------------------------------

def skinning_matrices_per_frame(skeleton: Skeleton, poses: Sequence[Pose]) -> _Float64:
    """(F, J, 4, 4) skinning matrices (model @ inverse bind) of F poses (quaternions x, y, z, w)."""

class WeightFitReport:
    """fit_weights' outcome; errors in metres over every vertex and frame."""

    @property
    def termination(self) -> Literal["converged", "max_sweeps", "cancelled"]: ...
    rmse_before: float
    rmse_after: float
    max_error: float
    bbox_diagonal: float
    @property
    def vertex_rmse(self) -> _Float64:
        """(V,) metres, after."""
    @property
    def sweep_rmse(self) -> _Float64:
        """(1 + sweeps,) metres: after the first pass, then after each Gauss-Seidel sweep."""
    time_seconds: float
    sweeps: int
    iterations: int
    num_degenerate: int
    num_pruned: int
    num_locked: int
    @property
    def backend(self) -> Literal["builtin", "ceres"]: ...
    ceres_converged: int
    ceres_no_convergence: int
    ceres_failed: int
    ceres_report: str

class TransformFitReport:
    """fit_transforms' outcome; errors in metres."""

    rmse_before: float
    rmse_after: float
    max_error: float
    @property
    def frame_rmse(self) -> _Float64:
        """(F,) metres, after."""
    time_seconds: float
    sweeps: int
    refine_iterations: int
    num_unsupported_joints: int

_FractionProgress = Callable[[float], bool | None]

def fit_weights(
    rest: npt.ArrayLike,
    skinning: npt.ArrayLike,
    frames: npt.ArrayLike,
    *,
    method: Literal["lbs", "dqs"] = "lbs",
    max_influences: int = 4,
    num_candidates: int = 0,
    smoothness: float = 0.0,
    max_sweeps: int = 20,
    sweep_tolerance: float = 1e-06,
    max_dqs_iterations: int = 30,
    backend: Literal["builtin", "ceres"] = "builtin",
    max_ceres_iterations: int = 100,
    report_rmse_before: bool = True,
    num_threads: int = 1,
    triangles: npt.ArrayLike | None = None,
    confidence: npt.ArrayLike | None = None,
    initial: tuple[npt.ArrayLike, npt.ArrayLike] | None = None,
    locked: npt.ArrayLike | None = None,
    joint_mask: npt.ArrayLike | None = None,
    candidates: npt.ArrayLike | None = None,
    progress: _FractionProgress | None = None,
) -> tuple[_UInt16, _Float32, WeightFitReport]:
    """rest (V, 3), skinning (F, J, 4, 4) or (F, J, 3, 4), frames (F, V, 3) -> ((V, k) uint16 joint indices,
    (V, k) float32 weights, report). Releases the GIL; Ctrl-C raises KeyboardInterrupt."""

def fit_transforms(
    rest: npt.ArrayLike,
    joint_indices: npt.ArrayLike,
    joint_weights: npt.ArrayLike,
    frames: npt.ArrayLike,
    *,
    method: Literal["lbs", "dqs"] = "lbs",
    max_sweeps: int = 10,
    sweep_tolerance: float = 1e-09,
    refine: bool = True,
    max_refine_iterations: int = 20,
    num_threads: int = 1,
    num_joints: int = 0,
    confidence: npt.ArrayLike | None = None,
    initial: npt.ArrayLike | None = None,
    locked_joints: npt.ArrayLike | None = None,
    progress: _FractionProgress | None = None,
) -> tuple[_Float64, TransformFitReport]:
    """rest (V, 3), (V, k) weights, frames (F, V, 3) -> ((F, J, 4, 4) rigid skinning matrices, report)."""

# ---- fitting: skinning decomposition -------------------------------------------------------------------

class DecomposeProgress:
    """What decompose's progress callback receives after every iteration."""

    stage: Literal["init", "alternate", "hierarchy"]
    iteration: int
    rmse: float
    rmse_relative: float

class DecomposeIteration:
    """One iteration of a decomposition: stage, iteration (within the stage), rmse (metres), seconds."""

    stage: Literal["init", "alternate", "hierarchy"]
    iteration: int
    rmse: float
    seconds: float

class DecomposeReport:
    """decompose's outcome; errors in metres over every vertex and frame."""

    iterations: list[DecomposeIteration]
    @property
    def iteration_rmse(self) -> _Float64:
        """(n,) metres, one per iteration."""
    @property
    def iteration_stages(self) -> list[str]: ...
    bbox_diagonal: float
    rmse_init: float
    rmse_free: float
    rmse_hierarchy: float
    rmse: float
    max_error: float
    @property
    def vertex_rmse(self) -> _Float64:
        """(V,) metres, final."""
    num_bones_used: int
    num_reseeded: int
    num_rejected_extrapolations: int
    num_bone_swaps: int
    stopped: bool
    @property
    def joint_drift(self) -> _Float64:
        """(B,) metres per joint (hierarchy only; else empty)."""
    max_joint_drift: float
    time_init: float
    time_alternate: float
    time_hierarchy: float
    time_total: float

class DecomposeResult:
    """decompose's result: B bones, F frames, V vertices, k influences."""

    joint_indices: _UInt16
    """(V, k) bone indices."""
    joint_weights: _Float32
    """(V, k) weights summing to one."""
    transforms: _Float64
    """(F, B, 4, 4) rigid skinning matrices, rest model space -> posed model space."""
    bone_rest: _Float64
    """(B, 4, 4) bone rest frames in model space (identity rotations)."""
    parents: _Int32 | None
    """(B,) bone parents, -1 for a root: a tree with hierarchy, else every bone a root."""
    skeleton: Skeleton | None
    """Joint j = bone j named 'bone_j': the inferred tree with hierarchy, else a forest of free bones."""
    poses: list[Pose]
    """F poses of the skeleton (local TRS, quaternions x, y, z, w)."""
    report: DecomposeReport

def decompose(
    rest: npt.ArrayLike,
    frames: npt.ArrayLike | Sequence[npt.ArrayLike],
    *,
    triangles: npt.ArrayLike | None = None,
    progress: Callable[[DecomposeProgress], bool | None] | None = None,
    num_bones: int = 0,
    method: Literal["lbs", "dqs"] = "lbs",
    backend: Literal["builtin", "ceres"] = "builtin",
    max_influences: int = 4,
    smoothness: float = 0.0,
    max_iterations: int = 30,
    tolerance: float = 0.0001,
    patience: int = 3,
    acceleration_depth: int = 5,
    max_bone_swaps: int = 4,
    init_iterations: int = 10,
    init_oversegment: float = 2.0,
    min_cluster_size: int = 0,
    neighbours: int = 8,
    seed: int = 0,
    hierarchy: bool = False,
    root_bone: int = -1,
    hierarchy_iterations: int = 2,
    pose_max_iterations: int = 50,
    num_threads: int = 1,
) -> DecomposeResult:
    """rest (V, 3), frames (F, V, 3) or F (V, 3) arrays -> bones, (V, k) weights, (F, B, 4, 4) transforms
    and a Skeleton with F Poses (quaternions x, y, z, w; a joint tree with hierarchy=True, else a forest).
    num_bones is required (1 .. V).
    Releases the GIL; Ctrl-C raises KeyboardInterrupt after the current iteration."""
