"""LBS, DQS, centres of rotation and blend over whole meshes, against numpy and against each other."""

import threading
import time

import numpy as np
import pytest

import numpy_reference as ref
import rigsolve
from helpers import random_trs, random_unit_vectors, random_weights, rigid_skinning

V, J, K = 500, 9, 4


def scaled_skinning(rng, j):
    """Skinning matrices with positive non-uniform scale (a stretch part for DQS)."""
    t, q, s = random_trs(rng, j, scale=(0.6, 1.5))
    return ref.trs_to_matrix(t, q, s)


@pytest.fixture
def mesh(rng):
    positions = rng.normal(size=(V, 3))
    normals = random_unit_vectors(rng, V)
    idx, w = random_weights(rng, V, K, J)
    return positions, normals, idx, w


# ---- LBS ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("make", [rigid_skinning, scaled_skinning])
def test_lbs_matches_numpy(rng, mesh, make):
    positions, normals, idx, w = mesh
    skin = make(rng, J)
    p_ref, n_ref = ref.lbs(skin, positions, idx, w, normals)
    p = rigsolve.skin_lbs(skin, positions, idx, w)
    assert p.dtype == np.float64 and p.shape == (V, 3)
    np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-10)
    p2, n2 = rigsolve.skin_lbs(skin, positions, idx, w, normals=normals)
    np.testing.assert_allclose(p2, p_ref, rtol=0, atol=1e-10)
    np.testing.assert_allclose(n2, n_ref, rtol=0, atol=1e-9)
    p3, n3 = rigsolve.skin("lbs", skin, positions, idx, w, normals=normals, reference=True)
    np.testing.assert_allclose(p3, p_ref, rtol=0, atol=1e-10)
    np.testing.assert_allclose(n3, n_ref, rtol=0, atol=1e-9)


def test_lbs_float32(rng, mesh):
    positions, normals, idx, w = mesh
    skin = rigid_skinning(rng, J)
    p32, n32 = rigsolve.skin_lbs(skin, positions.astype(np.float32), idx, w, normals=normals.astype(np.float32))
    assert p32.dtype == np.float32 and n32.dtype == np.float32
    p_ref, n_ref = ref.lbs(skin, positions.astype(np.float32), idx, w, normals.astype(np.float32))
    np.testing.assert_allclose(p32, p_ref, rtol=0, atol=2e-5)
    np.testing.assert_allclose(n32, n_ref, rtol=0, atol=2e-5)


# ---- DQS ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("make", [rigid_skinning, scaled_skinning])
def test_dqs_matches_numpy(rng, mesh, make):
    positions, normals, idx, w = mesh
    skin = make(rng, J)
    p_ref, n_ref = ref.dqs(skin, positions, idx, w, normals)
    p, n = rigsolve.skin_dqs(skin, positions, idx, w, normals=normals)
    np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(n, n_ref, rtol=0, atol=1e-8)
    p_r = rigsolve.skin_dqs(skin, positions, idx, w, reference=True)
    np.testing.assert_allclose(p_r, p_ref, rtol=0, atol=1e-9)
    p32 = rigsolve.skin_dqs(skin, positions.astype(np.float32), idx, w)
    np.testing.assert_allclose(p32, p_ref, rtol=0, atol=5e-5)


def test_dqs_aligns_signs_to_the_largest_weight(rng):
    # Two joints rotated 170 and -170 degrees about Z: their quaternions lie in opposite hemispheres.
    # Blended without sign alignment the real parts nearly cancel; aligned, the vertex turns ~180.
    def rot_z(a):
        m = np.eye(4)
        m[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
        return m

    skin = np.stack([rot_z(np.radians(170)), rot_z(np.radians(-170))])
    positions = np.array([[1.0, 0, 0], [1.0, 0, 0]])
    idx = np.array([[0, 1], [1, 0]], dtype=np.uint16)
    w = np.array([[0.6, 0.4], [0.6, 0.4]], dtype=np.float32)
    p = rigsolve.skin_dqs(skin, positions, idx, w)
    np.testing.assert_allclose(p, ref.dqs(skin, positions, idx, w), atol=1e-12)
    # Both vertices rotate the short way through 180 degrees: x ~ -1, unit length (normalised blend).
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), 1, atol=1e-12)
    assert np.all(p[:, 0] < -0.98)
    # LBS collapses towards the axis instead.
    assert np.all(np.linalg.norm(rigsolve.skin_lbs(skin, positions, idx, w), axis=1) < 0.99)


def test_dqs_normalises_the_dual_quaternion_blend(rng, mesh):
    # Weights summing to 3: the rigid part (rotation and translation) is normalised, the stretch part
    # blends linearly (3 I here), so the result is R (3 v) + t, not a translation scaled by 3.
    positions, _, idx, w = mesh
    skin = rigid_skinning(rng, J)
    a = rigsolve.skin_dqs(skin, 3 * positions, idx, w)
    b = rigsolve.skin_dqs(skin, positions, idx, w * 3)
    np.testing.assert_allclose(b, a, atol=1e-6)  # w * 3 rounds in float32


# ---- Invariants shared by every method --------------------------------------------------------------


@pytest.mark.parametrize("method", rigsolve.SKINNING_METHODS)
def test_identity_gives_rest_and_rigid_moves_rigidly(rng, mesh, method):
    positions, normals, idx, w = mesh
    centers = positions + 0.1 if method == "cor" else None
    ident = np.broadcast_to(np.eye(4), (J, 4, 4))
    # Tolerance: float32 weights sum to one only to ~6e-8, and every method scales by that sum.
    p, n = rigsolve.skin(method, ident, positions, idx, w, normals=normals, centers=centers)
    np.testing.assert_allclose(p, positions, atol=1e-6)
    np.testing.assert_allclose(n, normals, atol=1e-12)
    one = rigid_skinning(rng, 1)[0]
    same = np.broadcast_to(one, (J, 4, 4))
    p = rigsolve.skin(method, same, positions, idx, w, centers=centers)
    np.testing.assert_allclose(p, positions @ one[:3, :3].T + one[:3, 3], atol=1e-6)


def test_blend_mixes_lbs_and_dqs(rng, mesh):
    positions, _, idx, w = mesh
    skin = rigid_skinning(rng, J)
    lbs = rigsolve.skin_lbs(skin, positions, idx, w)
    dqs = rigsolve.skin_dqs(skin, positions, idx, w)
    np.testing.assert_allclose(rigsolve.skin_blend(skin, positions, idx, w, 0.0), lbs, atol=1e-10)
    np.testing.assert_allclose(rigsolve.skin_blend(skin, positions, idx, w, 1.0), dqs, atol=1e-10)
    np.testing.assert_allclose(rigsolve.skin_blend(skin, positions, idx, w), 0.5 * (lbs + dqs), atol=1e-10)
    b = rng.uniform(size=V)
    np.testing.assert_allclose(
        rigsolve.skin("blend", skin, positions, idx, w, blend=b), (1 - b)[:, None] * lbs + b[:, None] * dqs, atol=1e-6
    )


def test_cor_on_the_sample_character(character):
    skeleton = character.skins[0].skeleton
    prim = character.meshes[0].primitives[0]
    centers = rigsolve.rotation_centers(prim.positions, prim.faces, prim.joint_indices, prim.joint_weights)
    assert centers.shape == prim.positions.shape and centers.dtype == np.float64
    single = np.count_nonzero(prim.joint_weights, axis=1) == 1
    np.testing.assert_allclose(centers[single], prim.positions[single])  # rigid vertices: their own position
    # Centres of blended vertices lie near the bone axis (x = z = 0) at about the vertex's height.
    blended = ~single
    assert np.all(np.hypot(centers[blended, 0], centers[blended, 2]) < 0.05)
    pose = character.animations[0].sample(skeleton, 0.25)
    skin = rigsolve.skinning_matrices(skeleton, pose)
    p = rigsolve.skin_cor(skin, prim.positions, prim.joint_indices, prim.joint_weights, centers)
    p_ref = rigsolve.skin_cor(skin, prim.positions, prim.joint_indices, prim.joint_weights, centers, reference=True)
    np.testing.assert_allclose(p, p_ref, atol=1e-10)
    with pytest.raises(TypeError):
        rigsolve.skin_cor(skin, prim.positions, prim.joint_indices, prim.joint_weights)  # centers is required
    with pytest.raises(ValueError, match="centers"):
        rigsolve.skin("cor", skin, prim.positions, prim.joint_indices, prim.joint_weights)


# ---- Layouts, copies, threads -----------------------------------------------------------------------


def test_strided_and_fortran_inputs(rng, mesh):
    positions, normals, idx, w = mesh
    skin = rigid_skinning(rng, J)
    expected = rigsolve.skin_dqs(skin, positions, idx, w)
    interleaved = np.empty((V, 6))
    interleaved[:, :3] = positions
    interleaved[:, 3:] = normals
    np.testing.assert_array_equal(rigsolve.skin_dqs(skin, interleaved[:, :3], idx, w), expected)  # AoS view
    np.testing.assert_array_equal(rigsolve.skin_dqs(skin, np.asfortranarray(positions), idx, w), expected)  # SoA
    # Negative strides are copied first; the vertex order changes, so compare to rounding.
    np.testing.assert_allclose(rigsolve.skin_dqs(skin, positions[::-1], idx[::-1], w[::-1]), expected[::-1],
                               rtol=0, atol=1e-13)
    wide = np.zeros((V, 8), dtype=np.float32)
    wide[:, :K] = w
    np.testing.assert_array_equal(rigsolve.skin_dqs(skin, positions, idx, wide[:, :K]), expected)  # row stride 8
    np.testing.assert_allclose(rigsolve.skin_dqs(skin, positions, idx.astype(np.int64), w.astype(np.float64)),
                               expected, atol=1e-12)


def test_out_arguments(rng, mesh):
    positions, normals, idx, w = mesh
    skin = rigid_skinning(rng, J)
    expected_p, expected_n = rigsolve.skin_lbs(skin, positions, idx, w, normals=normals)
    out = np.empty_like(positions)
    out_n = np.empty((3, V)).T  # transposed (strided) output
    p, n = rigsolve.skin_lbs(skin, positions, idx, w, normals=normals, out=out, out_normals=out_n)
    assert p is out and n is out_n
    np.testing.assert_array_equal(out, expected_p)
    np.testing.assert_array_equal(out_n, expected_n)
    in_place = positions.copy()
    in_place_n = normals.copy()
    rigsolve.skin_lbs(skin, in_place, idx, w, normals=in_place_n, out=in_place, out_normals=in_place_n)
    np.testing.assert_array_equal(in_place, expected_p)
    np.testing.assert_array_equal(in_place_n, expected_n)
    with pytest.raises(TypeError, match="dtype"):
        rigsolve.skin_lbs(skin, positions, idx, w, out=np.empty((V, 3), np.float32))
    big = np.zeros((V + 1, 3))
    big[:V] = positions
    with pytest.raises(ValueError, match="overlaps"):
        rigsolve.skin_lbs(skin, big[:V], idx, w, out=big[1:])  # shifted by one vertex: not in place
    with pytest.raises(ValueError, match="cannot be written in place"):
        rigsolve.skin_lbs(skin, positions, idx, w, out=np.empty_like(positions)[::-1])
    with pytest.raises(ValueError, match="read-only"):
        ro = np.empty((V, 3))
        ro.flags.writeable = False
        rigsolve.skin_lbs(skin, positions, idx, w, out=ro)
    with pytest.raises(ValueError, match="out_normals"):
        rigsolve.skin_lbs(skin, positions, idx, w, out_normals=np.empty((V, 3)))


def test_threads_give_identical_results(rng):
    v = 40000
    positions = rng.normal(size=(v, 3)).astype(np.float32)
    idx, w = random_weights(rng, v, 4, J)
    skin = rigid_skinning(rng, J)
    one = rigsolve.skin_dqs(skin, positions, idx, w, threads=1)
    for threads in (0, 2, 7):
        np.testing.assert_array_equal(rigsolve.skin_dqs(skin, positions, idx, w, threads=threads), one)
    with pytest.raises(ValueError, match="threads"):
        rigsolve.skin_dqs(skin, positions, idx, w, threads=-1)


def test_concurrent_python_threads(rng):
    # The kernels run without the GIL: several Python threads skinning at once get correct results.
    positions = rng.normal(size=(20000, 3))
    idx, w = random_weights(rng, 20000, 4, J)
    skins = [rigid_skinning(rng, J) for _ in range(6)]
    expected = [rigsolve.skin_lbs(s, positions, idx, w, threads=1) for s in skins]
    results = [None] * len(skins)

    def work(i):
        results[i] = rigsolve.skin_lbs(skins[i], positions, idx, w, threads=2)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(skins))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for got, want in zip(results, expected):
        np.testing.assert_array_equal(got, want)


def test_more_than_eight_influences(rng):
    positions = rng.normal(size=(100, 3))
    idx, w = random_weights(rng, 100, 12, 20)
    skin = rigid_skinning(rng, 20)
    np.testing.assert_allclose(rigsolve.skin_lbs(skin, positions, idx, w), ref.lbs(skin, positions, idx, w), atol=1e-10)
    np.testing.assert_allclose(rigsolve.skin_dqs(skin, positions, idx, w), ref.dqs(skin, positions, idx, w), atol=1e-9)


def test_empty_mesh(rng):
    skin = rigid_skinning(rng, 2)
    p = rigsolve.skin_dqs(skin, np.zeros((0, 3), np.float32), np.zeros((0, 4), np.uint16), np.zeros((0, 4), np.float32))
    assert p.shape == (0, 3) and p.dtype == np.float32


# ---- Weights helpers ---------------------------------------------------------------------------------


def test_dense_and_sparse_weights(rng):
    idx, w = random_weights(rng, 50, 4, J)
    dense = rigsolve.dense_weights(idx, w, J)
    assert dense.shape == (50, J) and dense.dtype == np.float64
    np.testing.assert_allclose(dense.sum(axis=1), 1, atol=1e-6)
    for v in range(50):
        for s in range(4):
            assert dense[v, idx[v, s]] == pytest.approx(w[v, s]) or w[v, s] == 0
    i2, w2 = rigsolve.sparse_weights(dense, 4)
    assert i2.dtype == np.uint16 and w2.dtype == np.float32 and i2.shape == (50, 4)
    np.testing.assert_allclose(rigsolve.dense_weights(i2, w2, J), dense, atol=1e-6)
    # Top-k with renormalisation, ties to the lower joint.
    i1, w1 = rigsolve.sparse_weights([[0.25, 0.25, 0.5, 0.0]], 2)
    np.testing.assert_array_equal(i1, [[2, 0]])
    np.testing.assert_allclose(w1, [[2 / 3, 1 / 3]])
    i0, w0 = rigsolve.sparse_weights([[0.0, 0.0], [1.0, 1.0]], 3, normalize=False)
    np.testing.assert_array_equal(w0, [[0, 0, 0], [1, 1, 0]])
    with pytest.raises(ValueError, match=r"dense\[0, 1\]"):
        rigsolve.sparse_weights([[0.5, -0.5]])
    with pytest.raises(ValueError, match="past the 3"):
        rigsolve.dense_weights([[3]], [[1.0]], 3)


def test_skinning_in_a_forked_child(rng):
    # multiprocessing forks on Linux: the child must not wait on the parent's worker threads.
    import multiprocessing

    positions = rng.normal(size=(30000, 3))
    idx, w = random_weights(rng, 30000, 4, J)
    skin = rigid_skinning(rng, J)
    expected = rigsolve.skin_lbs(skin, positions, idx, w, threads=2)  # the parent's pool exists now
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(1) as pool:
        got = pool.apply_async(_skin_lbs_two_threads, (skin, positions, idx, w)).get(timeout=60)
    np.testing.assert_array_equal(got, expected)


def _skin_lbs_two_threads(skin, positions, idx, w):  # module level: pickled by name for the child
    return rigsolve.skin_lbs(skin, positions, idx, w, threads=2)


def test_skinning_releases_the_gil(rng):
    # While a long skinning call runs in a worker thread, the main thread keeps executing Python. Were
    # the GIL held, the main thread would only see the call's first few milliseconds.
    v = 1_000_000
    positions = rng.normal(size=(v, 3))
    idx = rng.integers(0, J, size=(v, 4)).astype(np.uint16)
    w = np.full((v, 4), 0.25, np.float32)
    skin = rigid_skinning(rng, J)
    state = {"in_call": False, "duration": 0.0}

    def work():
        state["in_call"] = True
        start = time.perf_counter()
        rigsolve.skin_dqs(skin, positions, idx, w, threads=1, reference=True)
        state["duration"] = time.perf_counter() - start
        state["in_call"] = False

    worker = threading.Thread(target=work)
    seen = []
    worker.start()
    while worker.is_alive():
        if state["in_call"]:
            seen.append(time.perf_counter())
    worker.join()
    if state["duration"] < 0.05:
        pytest.skip(f"the call took {state['duration']:.3f} s: too short to tell")
    assert seen and seen[-1] - seen[0] > 0.5 * state["duration"]
