"""Generated fixtures for the rigsolve Python tests: random trees, poses, meshes and weights."""

import numpy as np


def random_quats(rng, n, max_angle=np.pi):
    """(n, 4) unit quaternions x, y, z, w, rotation angles up to max_angle."""
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = rng.uniform(0, max_angle, size=n)
    return np.column_stack([axis * np.sin(angle / 2)[:, None], np.cos(angle / 2)])


def random_parents(rng, j):
    """A random tree given parent-before-child: parents[i] < i, parents[0] = -1."""
    parents = np.full(j, -1)
    for i in range(1, j):
        parents[i] = rng.integers(0, i)
    return parents


def random_trs(rng, j, scale=(0.7, 1.3), uniform=False):
    t = rng.normal(scale=0.5, size=(j, 3))
    q = random_quats(rng, j)
    if uniform:
        s = np.repeat(rng.uniform(*scale, size=(j, 1)), 3, axis=1)
    else:
        s = rng.uniform(*scale, size=(j, 3))
    return t, q, s


def random_weights(rng, v, k, j, zeros=True):
    """(V, k) indices (uint16) and float32 weights summing to one, with some zero slots."""
    idx = np.stack([rng.choice(j, size=k, replace=False) for _ in range(v)]).astype(np.uint16)
    w = rng.uniform(0.05, 1.0, size=(v, k))
    if zeros and k > 1:
        w[rng.uniform(size=(v, k)) < 0.2] = 0
        w[:, 0] = np.maximum(w[:, 0], 0.1)
    w /= w.sum(axis=1, keepdims=True)
    return idx, w.astype(np.float32)


def random_unit_vectors(rng, v):
    n = rng.normal(size=(v, 3))
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def rigid_skinning(rng, j, max_angle=np.pi):
    """(J, 4, 4) random rigid motions."""
    from numpy_reference import quat_to_matrix

    m = np.zeros((j, 4, 4))
    m[:, :3, :3] = quat_to_matrix(random_quats(rng, j, max_angle))
    m[:, :3, 3] = rng.normal(size=(j, 3))
    m[:, 3, 3] = 1
    return m
