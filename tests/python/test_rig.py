"""Skeleton, Pose, forward kinematics, skinning matrices, animations and rotation helpers."""

import numpy as np
import pytest

import numpy_reference as ref
import rigsolve
from helpers import random_parents, random_quats, random_trs


def make_skeleton(rng, j=12, **kwargs):
    parents = random_parents(rng, j)
    t, q, s = random_trs(rng, j)
    names = [f"joint_{i}" for i in range(j)]
    return rigsolve.Skeleton(names, parents, t, q, s, **kwargs), (parents, t, q, s)


# ---- Skeleton --------------------------------------------------------------------------------------------


def test_skeleton_keeps_arrays(rng):
    s, (parents, t, q, sc) = make_skeleton(rng)
    assert s.num_joints == len(s) == 12
    # Stored depth-first: row r of the input is joint s.find_source(r); source_indices maps back.
    src = s.source_indices
    assert sorted(src) == list(range(12))
    assert s.names == [f"joint_{i}" for i in src]
    assert s.parents.dtype == np.int32
    for j in range(12):
        p = s.parents[j]
        assert p < j
        assert (p == -1 and parents[src[j]] == -1) or src[p] == parents[src[j]]
    np.testing.assert_allclose(s.rest_translations, t[src], rtol=0, atol=1e-15)
    np.testing.assert_allclose(s.rest_rotations, q[src], rtol=0, atol=1e-15)
    np.testing.assert_allclose(s.rest_scales, sc[src], rtol=0, atol=1e-15)
    assert s.find_joint("joint_5") == s.find_source(5)
    assert s.names[s.find_joint("joint_5")] == "joint_5" and s.find_joint("nope") == -1
    with pytest.raises(ValueError, match="read-only"):
        s.parents[0] = 3  # snapshots of an immutable skeleton


def test_default_inverse_binds_bind_at_rest(rng):
    s, (parents, t, q, sc) = make_skeleton(rng)
    model = ref.forward_kinematics(parents, t, q, sc)[s.source_indices]
    np.testing.assert_allclose(s.inverse_binds, np.linalg.inv(model), atol=1e-10)
    skin = rigsolve.skinning_matrices(s, s.rest_pose())
    np.testing.assert_allclose(skin, np.broadcast_to(np.eye(4), skin.shape), atol=1e-10)


def test_explicit_inverse_binds(rng):
    s0, (parents, t, q, sc) = make_skeleton(rng)
    names = [f"joint_{i}" for i in range(12)]
    ib = rng.normal(size=(12, 4, 4))
    ib[:, 3] = [0, 0, 0, 1]
    s = rigsolve.Skeleton(names, parents, t, q, sc, inverse_binds=ib)
    np.testing.assert_array_equal(s.inverse_binds, ib[s.source_indices])
    s34 = rigsolve.Skeleton(names, parents, t, q, sc, inverse_binds=ib[:, :3, :])
    np.testing.assert_array_equal(s34.inverse_binds, ib[s.source_indices])


def test_skeleton_reorders_children_before_parents():
    # Input order: child first. The skeleton stores parents first and remembers each joint's row.
    s = rigsolve.Skeleton(["hand", "arm", "root"], [1, 2, -1], translations=[[0, 1, 0], [0, 2, 0], [0, 3, 0]])
    assert s.names == ["root", "arm", "hand"]
    np.testing.assert_array_equal(s.parents, [-1, 0, 1])
    np.testing.assert_array_equal(s.source_indices, [2, 1, 0])
    np.testing.assert_array_equal(s.subtree_ends, [3, 3, 3])
    model = rigsolve.forward_kinematics(s, s.rest_pose())
    np.testing.assert_allclose(model[s.find_joint("hand"), :3, 3], [0, 6, 0])


@pytest.mark.parametrize(
    "names, parents, message",
    [
        (["a", "a"], [-1, 0], "a"),
        (["a", ""], [-1, 0], ""),
        (["a", "b"], [-1, 5], ""),
        (["a", "b"], [1, 0], ""),  # a cycle
        (["a", "b"], [-1, 1], ""),  # its own parent
        ([], [], ""),
    ],
)
def test_invalid_skeletons_raise_value_error(names, parents, message):
    with pytest.raises(ValueError, match=message):
        rigsolve.Skeleton(names, np.array(parents, dtype=np.int64))


def test_skeleton_argument_errors():
    with pytest.raises(ValueError, match=r"translations: expected shape \(J, 3\)"):
        rigsolve.Skeleton(["a", "b"], [-1, 0], translations=np.zeros((2, 4)))
    with pytest.raises(ValueError, match="parents"):
        rigsolve.Skeleton(["a", "b"], [-1, 0, 1])
    with pytest.raises(TypeError, match="parents: expected integers"):
        rigsolve.Skeleton(["a", "b"], [-1.0, 0.0])
    with pytest.raises(ValueError, match=r"translations\[1, 2\] is nan"):
        rigsolve.Skeleton(["a", "b"], [-1, 0], translations=[[0, 0, 0], [0, 0, np.nan]])
    with pytest.raises(ValueError, match="x, y, z, w"):
        rigsolve.Skeleton(["a"], [-1], rotations=[[0, 0, 0, 2.0]])
    with pytest.raises(ValueError, match="bottom row"):
        rigsolve.Skeleton(["a"], [-1], inverse_binds=np.ones((1, 4, 4)))
    with pytest.raises(ValueError, match="singular"):
        rigsolve.Skeleton(["a"], [-1], scales=[[0, 1, 1]])
    with pytest.raises(TypeError):
        rigsolve.Skeleton(["a"], [-1], translations=np.zeros((1, 3), dtype=complex))


# ---- Pose and forward kinematics ---------------------------------------------------------------------


def test_forward_kinematics_matches_numpy(rng):
    s, _ = make_skeleton(rng, j=20)
    t, q, sc = random_trs(rng, 20)
    pose = rigsolve.Pose(t, q, sc)
    expected = ref.forward_kinematics(s.parents, t, q, sc)
    np.testing.assert_allclose(rigsolve.forward_kinematics(s, pose), expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rigsolve.forward_kinematics(s, t, q, sc), expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        rigsolve.forward_kinematics(s, t, q), ref.forward_kinematics(s.parents, t, q, np.ones((20, 3))), atol=1e-12
    )
    skin = rigsolve.skinning_matrices(s, pose)
    np.testing.assert_allclose(skin, expected @ s.inverse_binds, atol=1e-12)
    np.testing.assert_allclose(rigsolve.skinning_matrices(s, expected), skin, atol=1e-12)


def test_forward_kinematics_float32_and_lists(rng):
    s, _ = make_skeleton(rng, j=3)
    t, q, sc = random_trs(rng, 3)
    a = rigsolve.forward_kinematics(s, t.astype(np.float32), q.astype(np.float32), sc.tolist())
    b = ref.forward_kinematics(s.parents, t.astype(np.float32), q.astype(np.float32), sc)
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_pose_arrays_are_owned_and_editable(rng):
    s, _ = make_skeleton(rng, j=4)
    pose = s.rest_pose()
    assert isinstance(pose, rigsolve.Pose) and pose.num_joints == len(pose) == 4
    np.testing.assert_array_equal(pose.rotations, s.rest_rotations)
    pose.rotations[2] = [0, 0, np.sin(0.4), np.cos(0.4)]  # in place: x, y, z, w
    assert pose.rotations[2, 3] == np.cos(0.4)
    copy = pose.copy()
    copy.translations[0] = 5
    assert not np.any(pose.translations[0] == 5)
    t = np.zeros((4, 3))
    p2 = rigsolve.Pose(t, pose.rotations, pose.scales)
    t[0] = 1  # the pose copied its input
    assert p2.translations[0, 0] == 0
    with pytest.raises(ValueError, match=r"rotations: expected shape \(J, 4\)"):
        pose.rotations = np.zeros((3, 4))
    rest = rigsolve.Pose(s)
    np.testing.assert_array_equal(rest.translations, s.rest_translations)


def test_forward_kinematics_rejects_bad_rotations(rng):
    s, _ = make_skeleton(rng, j=3)
    pose = s.rest_pose()
    pose.rotations[1] = [0, 0, 0, 0]
    with pytest.raises(ValueError, match=r"pose.rotations\[1\]: norm 0.0+ is not 1"):
        rigsolve.forward_kinematics(s, pose)
    pose = s.rest_pose()
    pose.translations[0, 1] = np.inf
    with pytest.raises(ValueError, match=r"pose.translations\[0, 1\] is inf"):
        rigsolve.skinning_matrices(s, pose)
    other, _ = make_skeleton(rng, j=5)
    with pytest.raises(ValueError, match="expected shape"):
        rigsolve.forward_kinematics(other, s.rest_pose())
    # Slightly off-unit quaternions (float32 files) are normalised.
    pose = s.rest_pose()
    pose.rotations[:] = [0, 0, 0, 1.0005]
    pose.scales[:] = 1
    np.testing.assert_allclose(rigsolve.forward_kinematics(s, pose)[:, :3, :3], np.broadcast_to(np.eye(3), (3, 3, 3)),
                               atol=1e-12)


# ---- Animation ---------------------------------------------------------------------------------------


def chain():
    return rigsolve.Skeleton(["root", "mid", "tip"], [-1, 0, 1], translations=[[0, 0, 0], [0, 1, 0], [0, 1, 0]])


def test_animation_linear_translation_and_slerp(rng):
    s = chain()
    qa, qb = random_quats(rng, 2)
    anim = rigsolve.Animation(
        "walk",
        [
            rigsolve.AnimationChannel(0, "translation", [0.0, 2.0], [[0, 0, 0], [2, 4, 6]]),
            rigsolve.AnimationChannel(1, "rotation", [0.0, 1.0], [qa, qb], "linear"),
            rigsolve.AnimationChannel(2, "scale", [0.0, 1.0], [[1, 1, 1], [3, 3, 3]], "step"),
        ],
    )
    assert anim.name == "walk" and anim.start_time == 0 and anim.end_time == 2
    assert [c.path for c in anim.channels] == ["translation", "rotation", "scale"]
    assert anim.channels[2].interpolation == "step"
    pose = anim.sample(s, 0.5)
    np.testing.assert_allclose(pose.translations[0], [0.5, 1, 1.5], atol=1e-12)
    expected = ref.slerp(qa, qb, 0.5)
    got = pose.rotations[1]
    np.testing.assert_allclose(got * np.sign(np.dot(got, expected)), expected, atol=1e-9)
    np.testing.assert_array_equal(pose.scales[2], [1, 1, 1])  # step holds the first key until t = 1
    np.testing.assert_array_equal(pose.translations[1], [0, 1, 0])  # untargeted: rest
    late = anim.sample(s, 10.0)  # clamped to the last key
    np.testing.assert_allclose(late.translations[0], [2, 4, 6])
    np.testing.assert_allclose(late.scales[2], [3, 3, 3])


def test_animation_base_pose_and_from_poses(rng):
    s = chain()
    poses = []
    for _ in range(3):
        t, q, sc = random_trs(rng, 3)
        poses.append(rigsolve.Pose(t, q, sc))
    anim = rigsolve.Animation.from_poses(s, [0.0, 0.5, 1.0], poses, name="keys")
    assert anim.name == "keys" and len(anim.channels) == 9
    mid = anim.sample(s, 0.5)
    np.testing.assert_allclose(mid.translations, poses[1].translations, atol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(mid.rotations * poses[1].rotations, axis=1)), 1, atol=1e-12)
    base = s.rest_pose()
    base.translations[:] = 7
    only_root = rigsolve.Animation("a", [rigsolve.AnimationChannel(0, "translation", [0.0], [[1, 2, 3]])])
    p = only_root.sample(s, 0.0, base=base)
    np.testing.assert_array_equal(p.translations, [[1, 2, 3], [7, 7, 7], [7, 7, 7]])


def test_cubicspline_channel():
    s = chain()
    # Values: (in-tangent, value, out-tangent) per key; zero tangents give a smoothstep in between.
    values = [[0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0], [1, 0, 0], [0, 0, 0]]
    anim = rigsolve.Animation("c", [rigsolve.AnimationChannel(0, "translation", [0, 1], values, "CUBICSPLINE")])
    assert anim.channels[0].interpolation == "cubicspline"
    assert anim.channels[0].values.shape == (6, 3)
    np.testing.assert_allclose(anim.sample(s, 0.5).translations[0], [0.5, 0, 0], atol=1e-12)
    np.testing.assert_allclose(anim.sample(s, 0.25).translations[0], [3 * 0.25**2 - 2 * 0.25**3, 0, 0], atol=1e-12)


def test_invalid_animations():
    with pytest.raises(ValueError, match="strictly increasing"):
        rigsolve.Animation("a", [rigsolve.AnimationChannel(0, "translation", [1.0, 0.0], [[0, 0, 0], [1, 1, 1]])])
    with pytest.raises(ValueError, match=r"values: expected shape \(K, 4\)"):
        rigsolve.AnimationChannel(0, "rotation", [0.0, 1.0], [[0, 0, 0], [1, 1, 1]])
    with pytest.raises(ValueError, match=r"\(3K, 3\)"):
        rigsolve.AnimationChannel(0, "translation", [0.0, 1.0], [[0, 0, 0], [1, 1, 1]], "cubicspline")
    with pytest.raises(ValueError, match="path"):
        rigsolve.AnimationChannel(0, "weights", [0.0], [[0, 0, 0]])
    with pytest.raises(ValueError, match="interpolation"):
        rigsolve.AnimationChannel(0, "scale", [0.0], [[0, 0, 0]], "bezier")
    with pytest.raises(ValueError, match="not finite"):
        rigsolve.Animation("a", [rigsolve.AnimationChannel(0, "scale", [0.0], [[np.nan, 0, 0]])])
    anim = rigsolve.Animation("a", [rigsolve.AnimationChannel(0, "scale", [0.0], [[1, 1, 1]])])
    with pytest.raises(ValueError, match="not finite"):
        anim.sample(chain(), float("nan"))


# ---- Rotation helpers ------------------------------------------------------------------------------


def test_quaternions_are_xyzw():
    q = rigsolve.axis_angle_to_quaternion([0, 0, np.pi / 2])
    np.testing.assert_allclose(q, [0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)], atol=1e-15)
    m = rigsolve.forward_kinematics(chain(), np.zeros((3, 3)), np.array([q, [0, 0, 0, 1], [0, 0, 0, 1]]))
    np.testing.assert_allclose(m[0, :3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-15)  # +90 degrees about Z


def test_axis_angle_round_trip(rng):
    v = rng.normal(size=(50, 3))
    v *= (rng.uniform(0, np.pi - 1e-3, size=50) / np.linalg.norm(v, axis=1))[:, None]
    q = rigsolve.axis_angle_to_quaternion(v)
    assert q.shape == (50, 4)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1, atol=1e-15)
    np.testing.assert_allclose(rigsolve.quaternion_to_axis_angle(q), v, atol=1e-12)
    np.testing.assert_allclose(rigsolve.quaternion_to_axis_angle(-q), v, atol=1e-12)  # q and -q agree
    with pytest.raises(ValueError, match="zero"):
        rigsolve.quaternion_to_axis_angle([0, 0, 0, 0])
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        rigsolve.axis_angle_to_quaternion(np.zeros((2, 4)))
