"""Rotation conversions, the one place where representations change.

Conventions kept across the project:
- rotation matrices act on column vectors, shape (..., 3, 3);
- quaternions are (w, x, y, z) everywhere in humangen; scipy's (x, y, z, w) order is converted here and nowhere else;
- 6D (Zhou et al. 2019) is the first two COLUMNS of the matrix, concatenated: (..., 6);
- Euler angles follow BVH: intrinsic rotations in the order the channels list them (scipy upper-case order), degrees.

numpy functions serve the data pipeline and evaluation; the torch functions at the end serve models and losses.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

# --- numpy -------------------------------------------------------------------------------------------------------


def _flat(x: np.ndarray, tail: int):
    x = np.asarray(x, dtype=np.float64)
    return x.reshape(-1, *x.shape[x.ndim - tail:]), x.shape[: x.ndim - tail]


def _axis_matrix(axis: str, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    m = np.zeros(c.shape + (3, 3))
    i = "XYZ".index(axis)
    j, k = (i + 1) % 3, (i + 2) % 3
    m[..., i, i] = 1.0
    m[..., j, j] = c
    m[..., k, k] = c
    m[..., j, k] = -s
    m[..., k, j] = s
    return m


def euler_to_matrix(angles: np.ndarray, order: str, degrees: bool = True) -> np.ndarray:
    """(..., 3) angles in `order` (e.g. "ZYX", intrinsic) -> (..., 3, 3).

    Written out as the product of three axis rotations rather than scipy's from_euler: same result (tested),
    about 20x faster, and BVH loading spends most of its time here.
    """
    order = order.upper()
    if len(order) != 3 or set(order) != set("XYZ"):
        raise ValueError(f"Euler order must be three of X, Y, Z, got {order!r}")
    a = np.asarray(angles, dtype=np.float64)
    if degrees:
        a = np.deg2rad(a)
    c, s = np.cos(a), np.sin(a)
    m = _axis_matrix(order[0], c[..., 0], s[..., 0])
    m = m @ _axis_matrix(order[1], c[..., 1], s[..., 1])
    return m @ _axis_matrix(order[2], c[..., 2], s[..., 2])


def matrix_to_euler(m: np.ndarray, order: str, degrees: bool = True) -> np.ndarray:
    """(..., 3, 3) -> (..., 3) intrinsic Euler angles in `order`."""
    flat, lead = _flat(m, 2)
    e = Rotation.from_matrix(flat).as_euler(order.upper(), degrees=degrees)
    return e.reshape(*lead, 3)


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 4) unit quaternions (w, x, y, z) with w >= 0."""
    flat, lead = _flat(m, 2)
    q = Rotation.from_matrix(flat).as_quat()[:, [3, 0, 1, 2]]
    q = q * np.where(q[:, :1] < 0, -1.0, 1.0)
    return q.reshape(*lead, 4)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions (w, x, y, z), normalised here -> (..., 3, 3)."""
    flat, lead = _flat(q, 1)
    m = Rotation.from_quat(flat[:, [1, 2, 3, 0]]).as_matrix()
    return m.reshape(*lead, 3, 3)


def axis_angle_to_matrix(aa: np.ndarray) -> np.ndarray:
    """(..., 3) rotation vectors (axis * angle in radians) -> (..., 3, 3)."""
    flat, lead = _flat(aa, 1)
    return Rotation.from_rotvec(flat).as_matrix().reshape(*lead, 3, 3)


def matrix_to_axis_angle(m: np.ndarray) -> np.ndarray:
    flat, lead = _flat(m, 2)
    return Rotation.from_matrix(flat).as_rotvec().reshape(*lead, 3)


def matrix_to_6d(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 6): first column then second column."""
    m = np.asarray(m)
    return np.concatenate([m[..., :, 0], m[..., :, 1]], axis=-1)


def sixd_to_matrix(d6: np.ndarray) -> np.ndarray:
    """(..., 6) -> (..., 3, 3) by Gram-Schmidt on the two columns."""
    d6 = np.asarray(d6, dtype=np.float64)
    a, b = d6[..., :3], d6[..., 3:]
    c0 = a / np.linalg.norm(a, axis=-1, keepdims=True).clip(1e-12)
    b = b - (c0 * b).sum(-1, keepdims=True) * c0
    c1 = b / np.linalg.norm(b, axis=-1, keepdims=True).clip(1e-12)
    c2 = np.cross(c0, c1)
    return np.stack([c0, c1, c2], axis=-1)


def nearest_rotation(m: np.ndarray) -> np.ndarray:
    """Project any (..., 3, 3) block onto the closest rotation in the Frobenius norm (SVD, det fixed to +1)."""
    m = np.asarray(m, dtype=np.float64)
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    d = np.where(d == 0, 1.0, d)
    u[..., :, 2] *= d[..., None]
    return u @ vt


def slerp(r0: np.ndarray, r1: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical interpolation between rotation matrices along the shortest arc.

    r0, r1: (..., 3, 3) broadcastable; t: (N,) fractions in [0, 1]. Returns (N, ..., 3, 3).
    """
    q0, q1 = matrix_to_quat(r0), matrix_to_quat(r1)
    q0, q1 = np.broadcast_arrays(q0, q1)
    q = quat_slerp(q0, q1, np.asarray(t, dtype=np.float64))
    return quat_to_matrix(q)


def quat_slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(..., 4), (..., 4), (N,) -> (N, ..., 4): every pair at every fraction."""
    t = np.asarray(t, dtype=np.float64).reshape(-1, *([1] * q0.ndim))
    return _slerp(q0[None], q1[None], t)


def slerp_pairs(r0: np.ndarray, r1: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Elementwise: r0, r1 (N, ..., 3, 3) and t (N,) -> (N, ..., 3, 3), pair i interpolated at t[i]."""
    q0, q1 = matrix_to_quat(r0), matrix_to_quat(r1)
    t = np.asarray(t, dtype=np.float64).reshape(-1, *([1] * (q0.ndim - 1)))
    return quat_to_matrix(_slerp(q0, q1, t))


def _slerp(q0, q1, t):
    """Shortest-arc slerp with t broadcast against q[..., :1]; lerp where the two are nearly equal."""
    dot = (q0 * q1).sum(-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot).clip(max=1.0)
    theta = np.arccos(dot)
    sin = np.sin(theta)
    small = sin < 1e-8
    safe = np.where(small, 1.0, sin)
    w0 = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    w1 = np.where(small, t, np.sin(t * theta) / safe)
    q = w0 * q0 + w1 * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def geodesic_angle(r0: np.ndarray, r1: np.ndarray) -> np.ndarray:
    """Angle in radians of r0^T r1, shape (...)."""
    rel = np.swapaxes(r0, -1, -2) @ r1
    cos = (np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


CANONICAL_UP = 1  # canonical frames are Y-up whatever the data's up axis, so one model or statistic serves both


def facing_rotation(root_rot: np.ndarray, up_axis: int, forward_axis: int, target_axis: int = 2) -> np.ndarray:
    """(..., 3, 3) root rotations -> (..., 3, 3) world-to-canonical rotations: the world's up axis onto +Y and
    the root's horizontal forward direction (its local `forward_axis`) onto +`target_axis` (Z by default; X for
    LaFAN1's metrics). For Y-up data this is a turn about Y.

    A root whose forward axis points straight up (never in walking) falls back to its third axis, then to the
    identity turn."""
    root_rot = np.asarray(root_rot, dtype=np.float64)
    if target_axis == CANONICAL_UP:
        raise ValueError(f"facing: the target axis {target_axis} must be horizontal in the canonical (Y-up) frame")
    eye = np.eye(3)

    def horizontal(axis):
        f = root_rot[..., :, axis].copy()
        f[..., up_axis] = 0.0
        return f, np.linalg.norm(f, axis=-1, keepdims=True)

    f, n = horizontal(forward_axis)
    alt, _ = horizontal(3 - up_axis - forward_axis) if forward_axis != up_axis else (f, n)
    f = np.where(n < 1e-6, alt, f)
    n = np.linalg.norm(f, axis=-1, keepdims=True)
    # the world axis that the turn about up takes onto the target: a fallback for a vertical forward axis
    fallback = eye[target_axis] if up_axis == CANONICAL_UP else eye[3 - up_axis - target_axis]
    f = np.where(n < 1e-9, fallback, f / np.maximum(n, 1e-12))
    up = np.broadcast_to(eye[up_axis], f.shape)
    # right-handed frames (forward, up, forward x up) in the world and (target, Y, target x Y) in the canonical
    # frame; R maps one onto the other
    src = np.stack([f, up, np.cross(f, up)], axis=-1)
    t, y = eye[target_axis], eye[CANONICAL_UP]
    dst = np.broadcast_to(np.stack([t, y, np.cross(t, y)], axis=-1), src.shape)
    return dst @ np.swapaxes(src, -1, -2)


# --- torch -------------------------------------------------------------------------------------------------------
# Imported lazily so the data pipeline runs without torch.


def sixd_to_matrix_torch(d6):
    """(..., 6) tensor -> (..., 3, 3), Gram-Schmidt; differentiable."""
    import torch

    a, b = d6[..., :3], d6[..., 3:]
    c0 = torch.nn.functional.normalize(a, dim=-1)
    b = b - (c0 * b).sum(-1, keepdim=True) * c0
    c1 = torch.nn.functional.normalize(b, dim=-1)
    c2 = torch.cross(c0, c1, dim=-1)
    return torch.stack([c0, c1, c2], dim=-1)


def matrix_to_6d_torch(m):
    import torch

    return torch.cat([m[..., :, 0], m[..., :, 1]], dim=-1)


def nearest_rotation_torch(m):
    """Projection onto SO(3) for tensors, as `nearest_rotation`."""
    import torch

    u, _, vt = torch.linalg.svd(m)
    d = torch.sign(torch.linalg.det(u @ vt))
    d = torch.where(d == 0, torch.ones_like(d), d)
    u = torch.cat([u[..., :, :2], u[..., :, 2:] * d[..., None, None]], dim=-1)
    return u @ vt
