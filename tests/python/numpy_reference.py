"""Independent numpy implementations of what the tests compare rigsolve against.

Written from the maths (glTF 2.0 node transforms; Kavan et al. 2008 for dual quaternion skinning), not
from rigsolve's C++: quaternions are x, y, z, w; matrices act on column vectors; every function works
on whole arrays.
"""

import numpy as np


def quat_to_matrix(q):
    """(..., 4) unit quaternions x, y, z, w -> (..., 3, 3) rotation matrices."""
    q = np.asarray(q, dtype=np.float64)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - z * w)
    m[..., 0, 2] = 2 * (x * z + y * w)
    m[..., 1, 0] = 2 * (x * y + z * w)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - x * w)
    m[..., 2, 0] = 2 * (x * z - y * w)
    m[..., 2, 1] = 2 * (y * z + x * w)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def matrix_to_quat(r):
    """(3, 3) rotation matrix -> unit quaternion x, y, z, w (Shepperd's method)."""
    t = np.trace(r)
    if t > 0:
        s = np.sqrt(t + 1.0) * 2
        q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s]
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2
        q = [0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s]
    elif r[1, 1] > r[2, 2]:
        s = np.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2
        q = [(r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s]
    else:
        s = np.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2
        q = [(r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s, (r[1, 0] - r[0, 1]) / s]
    q = np.array(q)
    return q / np.linalg.norm(q)


def quat_mul(a, b):
    """Hamilton product of x, y, z, w quaternions (a then b applied as a * b)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ])


def quat_conj(q):
    return np.array([-q[0], -q[1], -q[2], q[3]])


def trs_to_matrix(t, q, s):
    """(J, 3), (J, 4) x y z w, (J, 3) -> (J, 4, 4): p' = t + R (s * p)."""
    j = len(t)
    m = np.zeros((j, 4, 4))
    m[:, :3, :3] = quat_to_matrix(q) * np.asarray(s)[:, None, :]
    m[:, :3, 3] = t
    m[:, 3, 3] = 1
    return m


def forward_kinematics(parents, t, q, s):
    """Model matrices, visiting joints in any order (parents resolved recursively)."""
    local = trs_to_matrix(t, q, s)
    model = [None] * len(parents)

    def resolve(j):
        if model[j] is None:
            p = parents[j]
            model[j] = local[j] if p < 0 else resolve(p) @ local[j]
        return model[j]

    for j in range(len(parents)):
        resolve(j)
    return np.array(model)


def cofactor(a):
    """det(A) A^-T for (..., 3, 3) without dividing."""
    c = np.empty_like(a)
    c[..., :, 0] = np.cross(a[..., :, 1], a[..., :, 2])
    c[..., :, 1] = np.cross(a[..., :, 2], a[..., :, 0])
    c[..., :, 2] = np.cross(a[..., :, 0], a[..., :, 1])
    return c


def apply_normals(a, n):
    """Normals through each vertex's (V, 3, 3) linear part: cofactor, sign kept outward, renormalised."""
    out = np.einsum("vij,vj->vi", cofactor(a), n)
    out *= np.sign(np.linalg.det(a))[:, None]
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def lbs_affine(skinning, idx, w):
    """Per-vertex blended (V, 3, 4) matrices: sum_i w_i M_{j_i}."""
    return np.einsum("vk,vkij->vij", w.astype(np.float64), skinning[idx][:, :, :3, :])


def lbs(skinning, positions, idx, w, normals=None):
    m = lbs_affine(skinning, idx, w)
    p = np.einsum("vij,vj->vi", m[:, :, :3], positions) + m[:, :, 3]
    if normals is None:
        return p
    return p, apply_normals(m[:, :, :3], normals)


def polar_rotation(a):
    """The rotation of A's polar decomposition (det A > 0)."""
    u, _, vt = np.linalg.svd(a)
    r = u @ vt
    assert np.linalg.det(r) > 0
    return r


def split_rigid(skinning):
    """Per joint: unit dual quaternion (real, dual: x y z w each) and stretch S = R^T A."""
    real, dual, stretch = [], [], []
    for m in skinning:
        a, t = m[:3, :3], m[:3, 3]
        r = polar_rotation(a)
        q = matrix_to_quat(r)
        real.append(q)
        dual.append(0.5 * quat_mul(np.array([t[0], t[1], t[2], 0.0]), q))
        stretch.append(r.T @ a)
    return np.array(real), np.array(dual), np.array(stretch)


def dqs_affine(skinning, idx, w):
    """Per-vertex (V, 3, 4) maps of dual quaternion skinning.

    Signs aligned to the influence with the largest weight (the first such slot), blend normalised by
    the blended real part's norm: A = R(q / |q|) S, b = 2 vec(d conj(q)) / |q|^2.
    """
    real, dual, stretch = split_rigid(skinning)
    v, k = idx.shape
    out = np.zeros((v, 3, 4))
    w = w.astype(np.float64)
    for i in range(v):
        pivot = int(np.argmax(w[i]))  # first maximum
        qp = real[idx[i, pivot]]
        br, bd, bs = np.zeros(4), np.zeros(4), np.zeros((3, 3))
        for s in range(k):
            j, wi = idx[i, s], w[i, s]
            if wi == 0:
                continue
            sign = -1.0 if np.dot(qp, real[j]) < 0 else 1.0
            br += sign * wi * real[j]
            bd += sign * wi * dual[j]
            bs += wi * stretch[j]
        n2 = np.dot(br, br)
        t = 2 * quat_mul(bd, quat_conj(br))[:3] / n2
        out[i, :, :3] = quat_to_matrix(br / np.sqrt(n2)) @ bs
        out[i, :, 3] = t
    return out


def dqs(skinning, positions, idx, w, normals=None):
    m = dqs_affine(skinning, idx, w)
    p = np.einsum("vij,vj->vi", m[:, :, :3], positions) + m[:, :, 3]
    if normals is None:
        return p
    return p, apply_normals(m[:, :, :3], normals)


def slerp(a, b, t):
    """Short-path spherical interpolation of x, y, z, w quaternions."""
    d = np.dot(a, b)
    if d < 0:
        b, d = -b, -d
    angle = np.arccos(min(d, 1.0))
    if angle < 1e-9:
        return a
    return (np.sin((1 - t) * angle) * a + np.sin(t * angle) * b) / np.sin(angle)
