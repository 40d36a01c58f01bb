"""Weight and transform fitting (fit_weights, fit_transforms, skinning_matrices_per_frame) on small
generated problems: LBS weights recovered against a numpy LBS, DQS frames fitted better by DQS than by
LBS, errors on bad input, defaults from the C++ structs, progress and stopping."""

import os
import signal

import numpy as np
import pytest

import rigsolve


def numpy_lbs(skinning, rest, joint_indices, joint_weights):
    """(J, 4, 4) skinning, (V, 3) rest, (V, k) influences -> (V, 3): sum_i w_i (M_{j_i} p)."""
    homo = np.column_stack([rest, np.ones(len(rest))])
    per_joint = np.einsum("jab,vb->vja", skinning[:, :3, :], homo)  # (V, J, 3)
    picked = np.take_along_axis(per_joint, joint_indices.astype(np.int64)[:, :, None], axis=1)  # (V, k, 3)
    return np.einsum("vk,vka->va", joint_weights.astype(np.float64), picked)


@pytest.fixture(scope="module")
def problem():
    """The sample character posed at 12 times of its animation: rest, skinning (F, J, 4, 4), weights."""
    doc = rigsolve.sample_character(num_bones=4, segments=12, rings_per_bone=4)
    skeleton = doc.skins[0].skeleton
    prim = doc.meshes[0].primitives[0]
    anim = doc.animations[0]
    poses = [anim.sample(skeleton, t) for t in np.linspace(anim.start_time, anim.end_time, 12)]
    skinning = rigsolve.skinning_matrices_per_frame(skeleton, poses)
    return skeleton, poses, prim, skinning


def test_skinning_matrices_per_frame_match_single_pose(problem):
    skeleton, poses, _, skinning = problem
    assert skinning.shape == (len(poses), skeleton.num_joints, 4, 4)
    for pose, s in zip(poses, skinning):
        np.testing.assert_allclose(s, rigsolve.skinning_matrices(skeleton, pose), atol=1e-12)


def test_lbs_weights_recovered(problem):
    _, _, prim, skinning = problem
    rest = prim.positions
    frames = np.stack([numpy_lbs(s, rest, prim.joint_indices, prim.joint_weights) for s in skinning])
    ji, jw, report = rigsolve.fit_weights(rest, skinning, frames)
    assert ji.shape == jw.shape == (len(rest), 4) and ji.dtype == np.uint16 and jw.dtype == np.float32
    np.testing.assert_allclose(jw.sum(axis=1), 1, atol=1e-5)
    assert np.all(jw >= 0)
    truth = rigsolve.dense_weights(prim.joint_indices, prim.joint_weights, skinning.shape[1])
    fitted = rigsolve.dense_weights(ji, jw, skinning.shape[1])
    # Vertices at a rotation centre are explained equally well by other splits (report.num_degenerate):
    # nearly every vertex gets the generating weights back.
    assert np.mean(np.all(np.abs(fitted - truth) < 1e-4, axis=1)) > 0.9
    refit = np.stack([numpy_lbs(s, rest, ji, jw) for s in skinning])
    assert np.sqrt(np.mean(np.sum((refit - frames) ** 2, axis=2))) < 1e-5
    assert report.termination == "converged"
    assert report.rmse_after < 1e-5 < report.rmse_before
    assert report.vertex_rmse.shape == (len(rest),)
    # float32 rest and a list of frames are accepted too
    ji2, jw2, _ = rigsolve.fit_weights(rest.astype(np.float32), skinning[:, :, :3, :], list(frames))
    np.testing.assert_allclose(rigsolve.dense_weights(ji2, jw2, skinning.shape[1]), fitted, atol=1e-3)


def test_dqs_fit_beats_lbs_fit_on_dqs_frames(problem):
    _, _, prim, skinning = problem
    rest = prim.positions
    frames = np.stack([rigsolve.skin_dqs(s, rest, prim.joint_indices, prim.joint_weights) for s in skinning])
    *_, lbs = rigsolve.fit_weights(rest, skinning, frames, method="lbs")
    *_, dqs = rigsolve.fit_weights(rest, skinning, frames, method="dqs")
    assert dqs.rmse_after < 0.5 * lbs.rmse_after
    assert dqs.rmse_after < 1e-3 * dqs.bbox_diagonal


def test_ceres_backend_matches_builtin(problem):
    _, _, prim, skinning = problem
    rest = prim.positions
    frames = np.stack([numpy_lbs(s, rest, prim.joint_indices, prim.joint_weights) for s in skinning])
    ji, jw, builtin = rigsolve.fit_weights(rest, skinning, frames)
    cji, cjw, ceres = rigsolve.fit_weights(rest, skinning, frames, backend="ceres")
    assert (builtin.backend, ceres.backend) == ("builtin", "ceres")
    assert ceres.ceres_converged > 0 and ceres.ceres_report.startswith("vertex ")
    assert builtin.ceres_converged == 0 and builtin.ceres_report == ""
    assert ceres.rmse_after < 1e-5
    n = skinning.shape[1]
    diff = np.abs(rigsolve.dense_weights(ji, jw, n) - rigsolve.dense_weights(cji, cjw, n))
    # Vertices whose split is not unique (report.num_degenerate) may differ: nearly all agree.
    assert np.mean(np.all(diff < 1e-4, axis=1)) > 0.9
    with pytest.raises(ValueError, match="backend"):
        rigsolve.fit_weights(rest, skinning, frames, backend="tiny")


def test_smoothness_locks_and_mask(problem):
    _, _, prim, skinning = problem
    rest = prim.positions
    frames = np.stack([numpy_lbs(s, rest, prim.joint_indices, prim.joint_weights) for s in skinning])
    locked = np.zeros(len(rest), bool)
    locked[:5] = True
    ji, jw, report = rigsolve.fit_weights(rest, skinning, frames, triangles=prim.faces, smoothness=1e-3,
                                          initial=(prim.joint_indices, prim.joint_weights), locked=locked,
                                          joint_mask=[True, True, True, False], num_threads=2)
    assert report.sweeps >= 1 and report.num_locked == 5
    assert not np.any((ji[5:] == 3) & (jw[5:] > 0))


def test_fit_transforms_recovers_rigid_motions(problem):
    _, _, prim, skinning = problem
    rest = prim.positions
    frames = np.stack([numpy_lbs(s, rest, prim.joint_indices, prim.joint_weights) for s in skinning])
    transforms, report = rigsolve.fit_transforms(rest, prim.joint_indices, prim.joint_weights, frames)
    assert transforms.shape == skinning.shape
    assert report.rmse_after < 1e-6 and report.frame_rmse.shape == (len(frames),)
    np.testing.assert_allclose(transforms[:, :, 3], np.tile([0, 0, 0, 1.0], transforms.shape[:2] + (1,)))
    r = transforms[:, :, :3, :3]
    np.testing.assert_allclose(np.einsum("fjab,fjcb->fjac", r, r), np.broadcast_to(np.eye(3), r.shape), atol=1e-9)


def test_bad_shapes_and_dtypes(problem):
    _, _, prim, skinning = problem
    rest = prim.positions
    frames = np.repeat(rest[None], len(skinning), axis=0)
    with pytest.raises(ValueError, match="rest"):
        rigsolve.fit_weights(rest[:, :2], skinning, frames)
    with pytest.raises(ValueError, match="frames"):
        rigsolve.fit_weights(rest, skinning, frames[:, :-1])
    with pytest.raises(ValueError, match="skinning"):
        rigsolve.fit_weights(rest, skinning[:-1], frames)
    with pytest.raises(TypeError):
        rigsolve.fit_weights(rest.astype(str), skinning, frames)
    with pytest.raises(TypeError, match="locked"):
        rigsolve.fit_weights(rest, skinning, frames, locked=np.zeros(len(rest)))
    with pytest.raises(TypeError, match="unexpected keyword argument 'max_influence'"):
        rigsolve.fit_weights(rest, skinning, frames, max_influence=3)
    with pytest.raises(TypeError, match="max_influences: expected int"):
        rigsolve.fit_weights(rest, skinning, frames, max_influences=2.5)
    with pytest.raises(ValueError, match="'cor' is not one of"):
        rigsolve.fit_weights(rest, skinning, frames, method="cor")
    # The C++ Validate() message, unchanged.
    with pytest.raises(ValueError, match="max_influences"):
        rigsolve.fit_weights(rest, skinning, frames, max_influences=9)
    with pytest.raises(ValueError, match="joint_mask"):
        rigsolve.fit_weights(rest, skinning, frames, joint_mask=np.zeros(4, bool))
    bad = frames.copy()
    bad[0, 3, 1] = np.nan
    with pytest.raises(ValueError):
        rigsolve.fit_weights(rest, skinning, bad)
    with pytest.raises(ValueError, match="joint_weights"):
        rigsolve.fit_transforms(rest, prim.joint_indices, prim.joint_weights[:-1], frames)
    with pytest.raises(ValueError, match="max_refine_iterations"):
        rigsolve.fit_transforms(rest, prim.joint_indices, prim.joint_weights, frames, max_refine_iterations=0)
    with pytest.raises(TypeError, match="rigsolve.Pose"):
        rigsolve.skinning_matrices_per_frame(problem[0], [1, 2])


def test_defaults_are_the_cpp_defaults():
    w = rigsolve.default_options("weight_fit")
    # WeightFitOptions in weight_fit.h: LBS, 4 influences, no smoothness, 20 sweeps, 1 thread.
    assert (w["method"], w["max_influences"], w["smoothness"], w["max_sweeps"], w["num_threads"]) == ("lbs", 4, 0.0, 20, 1)
    t = rigsolve.default_options("transform_fit")
    assert (t["method"], t["max_sweeps"], t["refine"], t["max_refine_iterations"]) == ("lbs", 10, True, 20)
    for name, default in w.items():
        if default is not None:
            assert f"{name} (" in rigsolve.fit_weights.__doc__ and f"default {default!r}" in rigsolve.fit_weights.__doc__


def test_progress_called_and_stops(problem):
    _, _, prim, skinning = problem
    rest = prim.positions
    frames = np.stack([rigsolve.skin_dqs(s, rest, prim.joint_indices, prim.joint_weights) for s in skinning])
    seen = []
    rigsolve.fit_weights(rest, skinning, frames, method="dqs", progress=seen.append)
    assert seen and all(0 <= f <= 1 for f in seen) and seen == sorted(seen) and seen[-1] == pytest.approx(1)
    # After the first pass (1/6 of a DQS fit's work): a normal return, termination 'cancelled'.
    _, jw, report = rigsolve.fit_weights(rest, skinning, frames, method="dqs", progress=lambda f: f < 0.3)
    assert report.termination == "cancelled"
    np.testing.assert_allclose(jw.sum(axis=1), 1, atol=1e-5)
    # Before every vertex has weights: the C++ failed status.
    with pytest.raises(RuntimeError, match="cancelled"):
        rigsolve.fit_weights(rest, skinning, frames, progress=lambda f: False)
    with pytest.raises(RuntimeError, match="cancel"):
        rigsolve.fit_transforms(rest, prim.joint_indices, prim.joint_weights, frames, progress=lambda f: False)

    def boom(f):
        raise KeyError("from the callback")

    with pytest.raises(KeyError, match="from the callback"):
        rigsolve.fit_weights(rest, skinning, frames, progress=boom)

    def interrupt(f):
        os.kill(os.getpid(), signal.SIGINT)  # as if the user pressed Ctrl-C

    with pytest.raises(KeyboardInterrupt):
        rigsolve.fit_weights(rest, skinning, frames, method="dqs", progress=interrupt)
    with pytest.raises(TypeError, match="progress"):
        rigsolve.fit_weights(rest, skinning, frames, progress=3)
