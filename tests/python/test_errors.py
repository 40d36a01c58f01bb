"""Bad input raises the documented Python exceptions: ValueError for bad shapes, values and C++ input
errors; TypeError for wrong dtypes; RuntimeError for other C++ failures, always with the message."""

import numpy as np
import pytest

import rigsolve
from helpers import random_weights, rigid_skinning

J = 4


@pytest.fixture
def args(rng):
    positions = rng.normal(size=(20, 3))
    idx, w = random_weights(rng, 20, 2, J)
    return rigid_skinning(rng, J), positions, idx, w


@pytest.mark.parametrize("fn", [rigsolve.skin_lbs, rigsolve.skin_dqs, rigsolve.skin_blend])
def test_bad_shapes(args, fn):
    skin, p, idx, w = args
    with pytest.raises(ValueError, match=r"positions: expected shape \(V, 3\)"):
        fn(skin, p[:, :2], idx, w)
    with pytest.raises(ValueError, match="joint_indices: expected shape"):
        fn(skin, p, idx[:-1], w)
    with pytest.raises(ValueError, match="joint_weights: expected shape"):
        fn(skin, p, idx, w[:, :1])
    with pytest.raises(ValueError, match="skinning: expected shape"):
        fn(skin[:, :2], p, idx, w)
    with pytest.raises(ValueError, match="normals: expected shape"):
        fn(skin, p, idx, w, normals=p[:-1])
    with pytest.raises(ValueError, match="k = 0"):
        fn(skin, p, idx[:, :0], w[:, :0])


@pytest.mark.parametrize("fn", [rigsolve.skin_lbs, rigsolve.skin_dqs])
def test_bad_dtypes(args, fn):
    skin, p, idx, w = args
    with pytest.raises(TypeError, match="positions: expected real numbers"):
        fn(skin, p.astype(complex), idx, w)
    with pytest.raises(TypeError, match="positions"):
        fn(skin, p > 0, idx, w)
    with pytest.raises(TypeError, match="joint_indices: expected integers"):
        fn(skin, p, idx.astype(np.float32), w)
    with pytest.raises(TypeError, match="joint_weights"):
        fn(skin, p, idx, w.astype(object))
    with pytest.raises(TypeError, match="skinning"):
        fn(skin.astype(complex), p, idx, w)
    with pytest.raises(TypeError, match="got None"):
        fn(skin, None, idx, w)
    # Integer positions are real numbers: converted to float64.
    assert fn(skin, np.zeros((20, 3), np.int32), idx, w).dtype == np.float64


@pytest.mark.parametrize("fn", [rigsolve.skin_lbs, rigsolve.skin_dqs])
def test_bad_values(args, fn):
    skin, p, idx, w = args
    bad = p.copy()
    bad[7, 1] = np.nan
    with pytest.raises(ValueError, match=r"positions\[7, 1\] is nan"):
        fn(skin, bad, idx, w)
    assert np.isnan(fn(skin, bad, idx, w, check_finite=False)[7]).any()
    nan_skin = skin.copy()
    nan_skin[2, 0, 0] = np.nan
    with pytest.raises(ValueError, match=r"skinning\[2, 0, 0\] is nan"):
        fn(nan_skin, p, idx, w)
    w2 = w.copy()
    w2[3, 1] = -0.5
    with pytest.raises(ValueError, match=r"joint_weights\[3, 1\]"):
        fn(skin, p, idx, w2)
    w2[3, 1] = np.inf
    with pytest.raises(ValueError, match=r"joint_weights\[3, 1\]"):
        fn(skin, p, idx, w2)
    idx2 = idx.copy()
    idx2[5, 0] = J  # weight of slot 0 is never zero in these fixtures
    with pytest.raises(ValueError, match=r"joint_indices\[5, 0\] = 4 .* past the 4 skinning matrices"):
        fn(skin, p, idx2, w)
    idx3 = idx.astype(np.int64)
    idx3[0, 0] = -1
    with pytest.raises(ValueError, match=r"outside \[0, 65535\]"):
        fn(skin, p, idx3, w)
    affine = skin.copy()
    affine[0, 3] = [0, 0, 1, 1]
    with pytest.raises(ValueError, match="bottom row"):
        fn(affine, p, idx, w)
    with pytest.raises(ValueError, match="no matrices"):
        fn(skin[:0], p, idx, w)


def test_blend_values(args):
    skin, p, idx, w = args
    with pytest.raises(ValueError, match=r"blend: 1.5.* outside \[0, 1\]"):
        rigsolve.skin_blend(skin, p, idx, w, 1.5)
    b = np.full(20, 0.5)
    b[4] = -1
    with pytest.raises(ValueError, match=r"blend\[4\]"):
        rigsolve.skin_blend(skin, p, idx, w, b)
    with pytest.raises(ValueError, match=r"blend: expected shape \(V,\)"):
        rigsolve.skin_blend(skin, p, idx, w, b[:3])


def test_unknown_method(args):
    skin, p, idx, w = args
    with pytest.raises(ValueError, match="unknown skinning method 'lbx'"):
        rigsolve.skin("lbx", skin, p, idx, w)
    with pytest.raises(ValueError, match="only method 'cor'"):
        rigsolve.skin("lbs", skin, p, idx, w, centers=p)


def test_status_codes_map_to_exceptions(tmp_path):
    # invalid_argument -> ValueError, with the C++ message unchanged.
    with pytest.raises(ValueError, match="segments is 2; expected >= 3"):
        rigsolve.sample_character(segments=2)
    # io_error -> RuntimeError.
    with pytest.raises(RuntimeError, match="no such file"):
        rigsolve.read_gltf(tmp_path / "absent.glb")
    # Rotation centre options: invalid_argument from RotationCenterOptions::Validate.
    with pytest.raises(ValueError, match="sigma"):
        rigsolve.rotation_centers(np.zeros((3, 3)), [[0, 1, 2]], [[0], [0], [0]], [[1.0], [1.0], [1.0]], sigma=0)
    with pytest.raises(ValueError, match=r"faces\[0, 2\] = 3"):
        rigsolve.rotation_centers(np.zeros((3, 3)), [[0, 1, 3]], [[0], [0], [0]], [[1.0], [1.0], [1.0]])
