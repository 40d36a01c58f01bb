"""Skinning decomposition (rigsolve.decompose) on a small generated sequence: the sample character's LBS
frames decomposed with the true bone count, the inferred hierarchy, errors on bad input, defaults from
the C++ struct, progress and stopping."""

import os
import signal

import numpy as np
import pytest

import rigsolve


@pytest.fixture(scope="module")
def sequence():
    """The 3-bone sample character (98 vertices) skinned (LBS) at 8 times of its animation."""
    doc = rigsolve.sample_character(num_bones=3, segments=8, rings_per_bone=3)
    skeleton = doc.skins[0].skeleton
    prim = doc.meshes[0].primitives[0]
    anim = doc.animations[0]
    poses = [anim.sample(skeleton, t) for t in np.linspace(anim.start_time, anim.end_time, 8)]
    skinning = rigsolve.skinning_matrices_per_frame(skeleton, poses)
    frames = np.stack([rigsolve.skin_lbs(m, prim.positions, prim.joint_indices, prim.joint_weights) for m in skinning])
    return skeleton.num_joints, prim.positions, prim.faces, frames


def diagonal(rest):
    return np.linalg.norm(rest.max(axis=0) - rest.min(axis=0))


def check_consistent(result, rest, frames, num_bones):
    v, f = len(rest), len(frames)
    ji, jw = result.joint_indices, result.joint_weights
    assert ji.shape == jw.shape == (v, 4) and ji.dtype == np.uint16 and jw.dtype == np.float32
    assert ji.max() < num_bones and np.all(jw >= 0)
    np.testing.assert_allclose(jw.sum(axis=1), 1, atol=1e-5)
    assert result.transforms.shape == (f, num_bones, 4, 4) and result.bone_rest.shape == (num_bones, 4, 4)
    rot = result.transforms[:, :, :3, :3]
    np.testing.assert_allclose(rot @ np.swapaxes(rot, -1, -2), np.broadcast_to(np.eye(3), rot.shape), atol=1e-9)
    np.testing.assert_allclose(result.bone_rest[:, :3, :3], np.broadcast_to(np.eye(3), (num_bones, 3, 3)))
    # The weights and transforms reproduce the report's error.
    skinned = np.stack([rigsolve.skin_lbs(m, rest, ji, jw) for m in result.transforms])
    err = np.sqrt(np.mean(np.sum((skinned - frames) ** 2, axis=2)))
    assert err == pytest.approx(result.report.rmse, rel=1e-3, abs=1e-7)
    assert result.report.vertex_rmse.shape == (v,)
    assert result.report.bbox_diagonal == pytest.approx(diagonal(rest))
    assert result.skeleton.num_joints == num_bones and len(result.poses) == f
    np.testing.assert_array_equal(result.skeleton.parents, result.parents)


def test_true_bone_count_reaches_small_rmse_and_keeps_every_bone(sequence):
    nb, rest, faces, frames = sequence
    result = rigsolve.decompose(rest, frames, triangles=faces, num_bones=nb)
    check_consistent(result, rest, frames, nb)
    report = result.report
    assert report.rmse < 1e-3 * report.bbox_diagonal
    assert report.rmse <= report.rmse_free + 1e-12 and report.rmse_free < report.rmse_init
    assert report.num_bones_used == nb and not report.stopped
    assert report.iterations and {it.stage for it in report.iterations} == {"init", "alternate"}
    assert report.iteration_stages == [it.stage for it in report.iterations]
    np.testing.assert_array_equal(report.iteration_rmse, [it.rmse for it in report.iterations])
    assert report.time_total >= report.time_init >= 0
    # Without hierarchy: a forest of free bones, every bone a root.
    np.testing.assert_array_equal(result.parents, -1)
    # Deterministic, and a list of frames (float32 too) gives the same answer without triangles too.
    again = rigsolve.decompose(rest.astype(np.float32), list(frames), num_bones=nb, seed=3)
    assert again.report.rmse < 1e-3 * again.report.bbox_diagonal
    same = rigsolve.decompose(rest.astype(np.float32), list(frames), num_bones=nb, seed=3)
    np.testing.assert_array_equal(again.transforms, same.transforms)


def test_hierarchy_gives_a_tree(sequence):
    nb, rest, faces, frames = sequence
    result = rigsolve.decompose(rest, frames, triangles=faces, num_bones=nb, hierarchy=True)
    check_consistent(result, rest, frames, nb)
    parents = result.parents
    assert parents.dtype == np.int32 and parents.shape == (nb,)
    # One root, parents before children: a tree over every bone.
    assert np.count_nonzero(parents == -1) == 1 and parents[0] == -1
    assert all(0 <= parents[b] < b for b in range(1, nb))
    assert result.skeleton.names == [f"bone_{b}" for b in range(nb)]
    # The transforms are the fitted poses' skinning matrices (children attached).
    for pose, m in zip(result.poses, result.transforms):
        np.testing.assert_allclose(rigsolve.skinning_matrices(result.skeleton, pose), m, atol=1e-8)
    report = result.report
    assert "hierarchy" in report.iteration_stages
    assert report.rmse == pytest.approx(report.rmse_hierarchy) and report.rmse < 1e-3 * report.bbox_diagonal
    assert report.joint_drift.shape == (nb,) and report.joint_drift[0] == 0
    assert report.max_joint_drift == pytest.approx(report.joint_drift.max())


def test_bad_shapes_and_options(sequence):
    nb, rest, faces, frames = sequence
    with pytest.raises(ValueError, match="rest"):
        rigsolve.decompose(rest[:, :2], frames, num_bones=nb)
    with pytest.raises(ValueError, match="frames"):
        rigsolve.decompose(rest, frames[:, :-1], num_bones=nb)
    with pytest.raises(ValueError, match="triangles"):
        rigsolve.decompose(rest, frames, num_bones=nb, triangles=faces + len(rest))
    nan = frames.copy()
    nan[2, 5, 1] = np.nan
    with pytest.raises(ValueError, match="nan|NaN|finite"):
        rigsolve.decompose(rest, nan, num_bones=nb)
    # The C++ ValidateDecompose messages: num_bones must be given, and in range.
    with pytest.raises(ValueError, match="num_bones"):
        rigsolve.decompose(rest, frames)
    with pytest.raises(ValueError, match="num_bones"):
        rigsolve.decompose(rest, frames, num_bones=len(rest) + 1)
    with pytest.raises(ValueError, match="max_influences"):
        rigsolve.decompose(rest, frames, num_bones=nb, max_influences=9)
    with pytest.raises(ValueError, match="root_bone"):
        rigsolve.decompose(rest, frames, num_bones=nb, hierarchy=True, root_bone=nb)
    with pytest.raises(ValueError, match="'cor' is not one of"):
        rigsolve.decompose(rest, frames, num_bones=nb, method="cor")
    with pytest.raises(TypeError, match="unexpected keyword argument 'num_bone'"):
        rigsolve.decompose(rest, frames, num_bone=nb)
    with pytest.raises(TypeError, match="hierarchy: expected bool"):
        rigsolve.decompose(rest, frames, num_bones=nb, hierarchy=1)
    with pytest.raises(TypeError, match="num_bones: expected int"):
        rigsolve.decompose(rest, frames, num_bones=2.0)
    with pytest.raises(TypeError, match="progress"):
        rigsolve.decompose(rest, frames, num_bones=nb, progress=3)


def test_defaults_are_the_cpp_defaults():
    d = rigsolve.default_options("decompose")
    # DecomposeOptions in decompose.h.
    assert d == {"num_bones": 0, "method": "lbs", "backend": "builtin", "max_influences": 4, "smoothness": 0.0, "max_iterations": 30,
                 "tolerance": 1e-4, "patience": 3, "acceleration_depth": 5, "max_bone_swaps": 4,
                 "init_iterations": 10, "init_oversegment": 2.0, "min_cluster_size": 0, "neighbours": 8,
                 "seed": 0, "hierarchy": False, "root_bone": -1, "hierarchy_iterations": 2,
                 "pose_max_iterations": 50, "num_threads": 1, "triangles": None, "progress": None}
    for name, default in d.items():
        assert f"{name} (" in rigsolve.decompose.__doc__
        if default is not None:
            assert f"default {default!r}" in rigsolve.decompose.__doc__


def test_progress_called_and_stops(sequence):
    nb, rest, faces, frames = sequence
    seen = []
    result = rigsolve.decompose(rest, frames, num_bones=nb, progress=seen.append)
    assert [p.stage for p in seen] == result.report.iteration_stages
    assert [p.rmse for p in seen] == pytest.approx(list(result.report.iteration_rmse))
    assert all(p.rmse_relative == pytest.approx(p.rmse / result.report.bbox_diagonal) for p in seen)
    # False stops: a normal return with report.stopped, the result consistent at the stage reached.
    calls = []
    stopped = rigsolve.decompose(rest, frames, num_bones=nb, progress=lambda p: calls.append(p) or len(calls) < 3)
    assert stopped.report.stopped and len(calls) == 3 and len(stopped.report.iterations) == 3
    np.testing.assert_allclose(stopped.joint_weights.sum(axis=1), 1, atol=1e-5)

    def boom(p):
        raise KeyError("from the callback")

    with pytest.raises(KeyError, match="from the callback"):
        rigsolve.decompose(rest, frames, num_bones=nb, progress=boom)

    def interrupt(p):
        os.kill(os.getpid(), signal.SIGINT)  # as if the user pressed Ctrl-C

    with pytest.raises(KeyboardInterrupt):
        rigsolve.decompose(rest, frames, num_bones=nb, progress=interrupt)


@pytest.mark.parametrize("hierarchy", [False, True])
def test_ceres_backend_decomposes_as_well(sequence, hierarchy):
    nb, rest, faces, frames = sequence
    assert rigsolve.default_options("decompose")["backend"] == "builtin"
    builtin = rigsolve.decompose(rest, frames, triangles=faces, num_bones=nb, hierarchy=hierarchy)
    ceres = rigsolve.decompose(rest, frames, triangles=faces, num_bones=nb, hierarchy=hierarchy, backend="ceres")
    check_consistent(ceres, rest, frames, nb)
    # Both reach the frames; the rest of the tolerance is the alternation's stopping, not the solver.
    assert ceres.report.rmse < 1e-3 * ceres.report.bbox_diagonal
    assert ceres.report.rmse < 2 * builtin.report.rmse + 1e-6 * ceres.report.bbox_diagonal
    with pytest.raises(ValueError, match="builtin"):
        rigsolve.decompose(rest, frames, num_bones=nb, backend="lm")
