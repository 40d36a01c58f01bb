"""Pose fitting from Python: a generated character posed with a known pose through the bound LBS / DQS,
fitted back (rotations to 1e-6); markers; progress callbacks that observe and stop a fit; Ctrl-C;
options from the C++ defaults; errors."""

import os
import signal

import numpy as np
import pytest

import rigsolve
from helpers import random_quats


@pytest.fixture(scope="module")
def rigged():
    doc = rigsolve.sample_character(num_bones=4, segments=12, rings_per_bone=4)
    prim = doc.meshes[0].primitives[0]
    return doc.skins[0].skeleton, prim.positions, prim.joint_indices, prim.joint_weights


def known_pose(rng, skeleton, max_angle=0.6):
    """The rest pose with every joint turned by a random rotation up to max_angle, the root moved."""
    pose = skeleton.rest_pose()
    for j in range(skeleton.num_joints):
        q = random_quats(rng, 1, max_angle)[0]
        r = pose.rotations[j]
        # rest rotation * delta, x y z w
        x1, y1, z1, w1 = r
        x2, y2, z2, w2 = q
        pose.rotations[j] = [w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                             w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2]
    pose.translations[0] += rng.normal(scale=0.1, size=3)
    return pose


def skinned(method, skeleton, pose, rest, idx, w):
    return rigsolve.skin(method, rigsolve.skinning_matrices(skeleton, pose), rest, idx, w)


def random_frames(rng, rigged, n):
    """(n, V, 3) LBS frames of random known poses."""
    skeleton, rest, idx, w = rigged
    return np.stack([skinned("lbs", skeleton, known_pose(rng, skeleton), rest, idx, w) for _ in range(n)])


@pytest.mark.parametrize("method", ["lbs", "dqs"])
def test_fit_recovers_a_known_pose(rng, rigged, method):
    skeleton, rest, idx, w = rigged
    truth = [known_pose(rng, skeleton) for _ in range(2)]
    frames = np.stack([skinned(method, skeleton, p, rest, idx, w) for p in truth])
    fitter = rigsolve.PoseFitter(skeleton, rest, idx, w, method=method, max_iterations=200)
    assert fitter.num_observations == len(rest) and fitter.num_params > 0
    poses, report = fitter.fit(frames)
    assert report.status == "converged", report.message
    assert report.frame_status == ["converged", "converged"]
    assert len(poses) == 2 and report.rmse.shape == (2,)
    assert report.rmse.max() < 1e-7 and report.max_rmse_relative < 1e-7
    assert (report.initial_rmse > report.rmse).all()
    for fitted, expected in zip(poses, truth):
        # Rotations to 1e-6 radians.
        dots = np.clip(np.abs(np.sum(fitted.rotations * expected.rotations, axis=1)), 0, 1)
        assert (2 * np.arccos(dots)).max() < 1e-6
        np.testing.assert_allclose(fitted.translations[0], expected.translations[0], atol=1e-6)
    assert report.frames[0].iterations == report.iterations[0] and report.time_ms >= 0
    assert report.diagonal == pytest.approx(fitter.diagonal)


def test_fit_accepts_lists_and_start_poses(rng, rigged):
    skeleton, rest, idx, w = rigged
    truth = known_pose(rng, skeleton, 0.3)
    frame = skinned("lbs", skeleton, truth, rest, idx, w)
    fitter = rigsolve.PoseFitter(skeleton, rest, idx, w, smoothness_weight=0.0, window=2)
    poses, report = fitter.fit([frame, frame.astype(np.float32)], poses=[truth, truth])
    assert report.status == "converged"
    assert report.rmse[0] < 1e-7 and report.rmse[1] < 1e-5  # float32 rounding of the second frame


def test_robust_loss_and_missing_rows(rng, rigged):
    skeleton, rest, idx, w = rigged
    truth = known_pose(rng, skeleton, 0.3)
    frame = skinned("lbs", skeleton, truth, rest, idx, w)
    frame[::7] = np.nan
    poses, report = rigsolve.PoseFitter(skeleton, rest, idx, w, loss="huber:0.01", nan_is_missing=True).fit([frame])
    assert report.frames[0].observed == len(rest) - len(rest[::7])
    assert report.rmse[0] < 1e-6


def test_markers(rng, rigged):
    skeleton, rest, idx, w = rigged
    truth = known_pose(rng, skeleton, 0.4)
    markers = []
    for j in range(skeleton.num_joints):
        for k, off in enumerate([(0.2, 0, 0), (0, 0.3, 0), (0, 0, 0.2)]):
            markers.append(rigsolve.Marker.on_joint(f"m{j}_{k}", skeleton.names[j], off))
    markers.append(rigsolve.Marker.on_surface("skin", [0, 1, 2], [0.2, 0.3, 0.5]))
    model = rigsolve.forward_kinematics(skeleton, truth)
    observed = []
    for m in markers[:-1]:
        j = skeleton.find_joint(m.joint)
        observed.append(model[j, :3, :3] @ m.offset + model[j, :3, 3])
    verts = skinned("lbs", skeleton, truth, rest, idx, w)
    observed.append(0.2 * verts[0] + 0.3 * verts[1] + 0.5 * verts[2])
    observed = np.array(observed)
    observed[1] = np.nan  # a missing marker
    fitter = rigsolve.PoseFitter.for_markers(skeleton, rest, idx, w, markers, max_iterations=200)
    assert fitter.num_observations == len(markers)
    poses, report = fitter.fit(observed[None])
    assert report.status == "converged", report.message
    assert report.frames[0].observed == len(markers) - 1
    assert report.rmse[0] < 1e-7
    with pytest.raises(ValueError, match="no joint named 'nope'"):
        rigsolve.PoseFitter.for_markers(skeleton, rest, idx, w, [rigsolve.Marker.on_joint("m", "nope")])
    with pytest.raises(ValueError):
        rigsolve.PoseFitter.for_markers(skeleton, rest, idx, w, [rigsolve.Marker.on_surface("s", [10**6])])


def test_rig_limits_the_fit(rng, rigged):
    skeleton, rest, idx, w = rigged
    joints = {name: rigsolve.JointModel.ball() for name in skeleton.names}
    joints["bone_1"] = rigsolve.JointModel.hinge((0, 0, 1), -0.1, 0.1)
    rig = rigsolve.IkRig(skeleton, joints, root_translates=True, translation_joint=0)
    truth = known_pose(rng, skeleton, 0.5)
    frame = skinned("lbs", skeleton, truth, rest, idx, w)
    poses, report = rigsolve.PoseFitter(skeleton, rest, idx, w, rig=rig).fit([frame])
    assert rig.pose_within_limits(poses[0])
    other = rigsolve.IkRig(rigsolve.sample_character(num_bones=4).skins[0].skeleton, {"bone_0": rigsolve.JointModel.ball()})
    with pytest.raises(ValueError, match="another skeleton"):
        rigsolve.PoseFitter(skeleton, rest, idx, w, rig=other)


# ---- Progress, stopping, Ctrl-C ------------------------------------------------------------------------


def test_progress_callback_called(rng, rigged):
    skeleton, rest, idx, w = rigged
    frames = random_frames(rng, rigged, 3)
    seen = []
    fitter = rigsolve.PoseFitter(skeleton, rest, idx, w, progress=seen.append)
    poses, report = fitter.fit(frames)
    assert len(seen) == report.iterations.sum() > 0
    assert isinstance(seen[0], rigsolve.PoseFitProgress)
    assert seen[0].num_frames == 3 and seen[-1].frame == 2 and seen[-1].frames_done == 2
    assert all(np.isfinite(p.cost) for p in seen)
    # A per-fit callback overrides the fitter's; None turns it off for that fit.
    other = []
    fitter.fit(frames[:1], progress=other.append)
    assert other and len(seen) == report.iterations.sum()
    fitter.fit(frames[:1], progress=None)
    assert len(seen) == report.iterations.sum()


def test_progress_callback_stops_the_fit(rng, rigged):
    skeleton, rest, idx, w = rigged
    frames = random_frames(rng, rigged, 3)
    calls = []

    def stop_after_two(p):
        calls.append(p)
        return len(calls) < 2

    poses, report = rigsolve.PoseFitter(skeleton, rest, idx, w, progress=stop_after_two).fit(frames)
    assert report.status == "stopped"
    assert len(calls) == 2 and len(poses) == 3


def test_callback_exception_propagates(rng, rigged):
    skeleton, rest, idx, w = rigged
    frame = random_frames(rng, rigged, 1)[0]

    def boom(p):
        raise KeyError("from the progress callback")

    with pytest.raises(KeyError, match="from the progress callback"):
        rigsolve.PoseFitter(skeleton, rest, idx, w, progress=boom).fit([frame])


def test_ctrl_c_stops_the_fit(rng, rigged):
    skeleton, rest, idx, w = rigged
    frames = random_frames(rng, rigged, 20)
    calls = []

    def interrupt(p):
        calls.append(p)
        if len(calls) == 1:
            os.kill(os.getpid(), signal.SIGINT)  # as if the user pressed Ctrl-C

    fitter = rigsolve.PoseFitter(skeleton, rest, idx, w, progress=interrupt)
    with pytest.raises(KeyboardInterrupt):
        fitter.fit(frames)
    assert len(calls) <= 2
    poses, report = fitter.fit(frames[:1], progress=None)  # the fitter is still usable
    assert report.status == "converged"


# ---- Options and errors --------------------------------------------------------------------------------


def test_options_default_to_cpp(rigged):
    d = rigsolve.default_options("pose_fit")
    assert d["method"] == "lbs" and d["loss"] == "none" and d["rig"] is None and d["progress"] is None
    assert d["window"] >= 1 and d["threads"] >= 1 and d["fit_translations"] is False


def test_option_errors(rigged):
    skeleton, rest, idx, w = rigged
    with pytest.raises(ValueError, match="pose fit options: window must be >= 1"):
        rigsolve.PoseFitter(skeleton, rest, idx, w, window=0)
    with pytest.raises(ValueError, match="robust loss 'bogus'"):
        rigsolve.PoseFitter(skeleton, rest, idx, w, loss="bogus")
    with pytest.raises(ValueError, match="method: 'cor' is not one of 'lbs', 'dqs'"):
        rigsolve.PoseFitter(skeleton, rest, idx, w, method="cor")
    with pytest.raises(TypeError, match="unexpected keyword argument 'windows'"):
        rigsolve.PoseFitter(skeleton, rest, idx, w, windows=2)
    with pytest.raises(TypeError, match="rest_weight: expected float"):
        rigsolve.PoseFitter(skeleton, rest, idx, w, rest_weight="1")
    with pytest.raises(ValueError, match=r"confidence\[0\] must be finite and >= 0"):
        rigsolve.PoseFitter(skeleton, rest, idx, w, confidence=np.full(len(rest), -1.0))
    with pytest.raises(TypeError, match="progress: expected a callable"):
        rigsolve.PoseFitter(skeleton, rest, idx, w, progress=3)


def test_input_errors(rigged):
    skeleton, rest, idx, w = rigged
    with pytest.raises(ValueError, match=r"rest: expected shape \(V, 3\)"):
        rigsolve.PoseFitter(skeleton, rest[:, :2], idx, w)
    with pytest.raises(ValueError, match="joint_indices: expected shape"):
        rigsolve.PoseFitter(skeleton, rest, idx[:-1], w)
    with pytest.raises(TypeError, match="joint_indices: expected integers"):
        rigsolve.PoseFitter(skeleton, rest, idx.astype(float), w)
    fitter = rigsolve.PoseFitter(skeleton, rest, idx, w)
    with pytest.raises(ValueError, match=r"frames\[0\]: expected shape \(V, 3\)"):
        fitter.fit([rest[:-1]])
    with pytest.raises(ValueError, match=r"frames: expected shape \(F, V, 3\)"):
        fitter.fit(np.zeros((2, 5, 3)))
    with pytest.raises(ValueError, match="wrap it in a list"):
        fitter.fit(rest)
    with pytest.raises(TypeError, match="expected real numbers"):
        fitter.fit([rest.astype(str)])
    bad = rest.copy()
    bad[3, 1] = np.inf
    with pytest.raises(ValueError):
        fitter.fit([bad])
    with pytest.raises(ValueError):
        fitter.fit([rest], poses=[skeleton.rest_pose(), skeleton.rest_pose()])


@pytest.mark.parametrize("method", ["lbs", "dqs"])
def test_backends_agree_and_ceres_reports_its_summary(rng, rigged, method):
    skeleton, rest, idx, w = rigged
    truth = [known_pose(rng, skeleton) for _ in range(2)]
    frames = np.stack([skinned(method, skeleton, p, rest, idx, w) for p in truth])
    fits = {}
    for backend in ("builtin", "ceres"):
        fitter = rigsolve.PoseFitter(skeleton, rest, idx, w, method=method, backend=backend, max_iterations=200)
        poses, report = fitter.fit(frames)
        assert report.backend == backend and report.status == "converged", report.message
        assert report.rmse.max() < 1e-7
        fits[backend] = (poses, report)
    for a, b in zip(fits["builtin"][0], fits["ceres"][0]):
        dots = np.abs(np.sum(np.asarray(a.rotations) * np.asarray(b.rotations), axis=1))
        assert np.all(2 * np.arccos(np.clip(dots, -1, 1)) < 1e-6)
    frame = fits["ceres"][1].frames[0]
    assert frame.ceres_termination in ("CONVERGENCE", "USER_SUCCESS")
    assert "Ceres Solver Report" in frame.ceres_report
    assert fits["builtin"][1].frames[0].ceres_report == ""


def test_backend_and_ceres_losses_are_checked(rng, rigged):
    skeleton, rest, idx, w = rigged
    assert rigsolve.default_options("pose_fit")["backend"] == "builtin"
    frames = random_frames(rng, rigged, 1)
    frames[0, ::7] += 0.5  # outliers
    for loss in ("soft_l1:0.01", "arctan:0.01", "tukey:0.01"):
        fitted = [rigsolve.PoseFitter(skeleton, rest, idx, w, backend=b, loss=loss, max_iterations=200).fit(frames)[1]
                  for b in ("builtin", "ceres")]
        assert abs(fitted[1].rmse[0] - fitted[0].rmse[0]) <= 0.01 * fitted[0].rmse[0], loss
    with pytest.raises(ValueError, match="builtin"):
        rigsolve.PoseFitter(skeleton, rest, idx, w, backend="lm")
