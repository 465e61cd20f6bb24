"""Point preprocessing shared with Rust (docs: /work/notes/placement-contract.md, "Point preprocessing").

Owns: the exact farthest-point-sampling rule of `src/geometry/sampling.rs` in numpy (`fps_indices`,
`resample_to`), the preparation of a cloud for the networks (`prepare`: FPS to 1024 points and the
(x mean, y mean, z min) centring offset), and the 6-vector <-> 4x4 pose conversions (axis-angle) in
numpy and torch. Must not touch: dataset files (the reader is tools/dataset/load.py) or the networks.
"""

from __future__ import annotations

import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "dataset"))
from load import centre_offset  # noqa: E402  (the one implementation of the centring offset)

POINTS_PER_CLOUD = 1024


def fps_indices(points: np.ndarray, n: int) -> np.ndarray:
    """Indices [n] (int64) of farthest-point sampling with the Rust rule: start at index 0; f32 squared
    distances `dx*dx + dy*dy + dz*dz` evaluated left to right; nearest distance kept with a strict `<`
    (= np.minimum for finite values); next = largest nearest distance, lowest index on ties (np.argmax);
    fewer points than n: all points in FPS order, then that order repeats."""
    pts = np.ascontiguousarray(points, dtype=np.float32)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points have shape {pts.shape}, expected [N, 3]")
    count = pts.shape[0]
    if count == 0 or n == 0:
        return np.zeros(0, dtype=np.int64)
    take = min(n, count)
    x, y, z = pts[:, 0].copy(), pts[:, 1].copy(), pts[:, 2].copy()
    nearest = np.full(count, np.inf, dtype=np.float32)
    picked = np.empty(n, dtype=np.int64)
    current = 0
    for k in range(take):
        picked[k] = current
        dx = x - x[current]
        dy = y - y[current]
        dz = z - z[current]
        dist = dx * dx
        dist += dy * dy
        dist += dz * dz
        np.minimum(nearest, dist, out=nearest)
        current = int(np.argmax(nearest))
    for k in range(take, n):
        picked[k] = picked[k % take]
    return picked


def resample_to(points: np.ndarray, n: int = POINTS_PER_CLOUD) -> np.ndarray:
    """The cloud brought to exactly n points in FPS order (float32 [n, 3]), as Rust `resample_to`."""
    pts = np.asarray(points, dtype=np.float32)
    return pts[fps_indices(pts, n)]


def prepare(points: np.ndarray, n: int = POINTS_PER_CLOUD) -> tuple[np.ndarray, np.ndarray]:
    """A cloud as the networks see it: (centred points float32 [n, 3] in FPS order, offset float64 [3]).
    The offset is (mean x, mean y, min z) of the n resampled points, accumulated in f64."""
    resampled = resample_to(points, n)
    offset = centre_offset(resampled)
    return (resampled.astype(np.float64) - offset).astype(np.float32), offset


# ---------------------------------------------------------------------------------------------------
# Pose 6-vector [tx, ty, tz, rx, ry, rz] (translation m, axis * angle rad with angle in [0, pi]).


def axis_angle_to_matrix(rotvec: np.ndarray) -> np.ndarray:
    """Rotation matrices [..., 3, 3] of axis-angle vectors [..., 3] (Rodrigues; Taylor series near 0)."""
    r = np.asarray(rotvec, dtype=np.float64)
    theta2 = np.sum(r * r, axis=-1)[..., None, None]
    theta = np.sqrt(theta2)
    small = theta2 < 1e-12
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))
    k = np.zeros(r.shape[:-1] + (3, 3))
    k[..., 0, 1], k[..., 0, 2] = -r[..., 2], r[..., 1]
    k[..., 1, 0], k[..., 1, 2] = r[..., 2], -r[..., 0]
    k[..., 2, 0], k[..., 2, 1] = -r[..., 1], r[..., 0]
    return np.eye(3) + a * k + b * (k @ k)


def matrix_to_axis_angle(rot: np.ndarray) -> np.ndarray:
    """Axis-angle vectors [..., 3] (angle in [0, pi]) of rotation matrices [..., 3, 3]. Goes through a
    unit quaternion (Shepperd's branch choice) so it is accurate near 0 and near pi."""
    m = np.asarray(rot, dtype=np.float64)
    shape = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    q = np.empty((m.shape[0], 4))  # w, x, y, z
    tr = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    diag = np.stack([tr, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=1)
    branch = np.argmax(diag, axis=1)
    for i in range(m.shape[0]):
        r = m[i]
        if branch[i] == 0:
            s = np.sqrt(max(1.0 + tr[i], 0.0)) * 2.0
            q[i] = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
        elif branch[i] == 1:
            s = np.sqrt(max(1.0 + r[0, 0] - r[1, 1] - r[2, 2], 0.0)) * 2.0
            q[i] = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
        elif branch[i] == 2:
            s = np.sqrt(max(1.0 - r[0, 0] + r[1, 1] - r[2, 2], 0.0)) * 2.0
            q[i] = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
        else:
            s = np.sqrt(max(1.0 - r[0, 0] - r[1, 1] + r[2, 2], 0.0)) * 2.0
            q[i] = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1.0  # w >= 0 gives angle in [0, pi]
    v = q[:, 1:]
    sin_half = np.linalg.norm(v, axis=1)
    angle = 2.0 * np.arctan2(sin_half, q[:, 0])
    small = sin_half < 1e-12
    scale = np.where(small, 2.0 / np.maximum(q[:, 0], 1e-300), angle / np.where(small, 1.0, sin_half))
    return (v * scale[:, None]).reshape(shape + (3,))


def vec6_to_matrix(vec: np.ndarray) -> np.ndarray:
    """4x4 homogeneous transforms [..., 4, 4] of 6-vectors [..., 6]."""
    v = np.asarray(vec, dtype=np.float64)
    out = np.zeros(v.shape[:-1] + (4, 4))
    out[..., :3, :3] = axis_angle_to_matrix(v[..., 3:])
    out[..., :3, 3] = v[..., :3]
    out[..., 3, 3] = 1.0
    return out


def matrix_to_vec6(transform: np.ndarray) -> np.ndarray:
    """6-vectors [..., 6] of 4x4 rigid transforms [..., 4, 4]."""
    t = np.asarray(transform, dtype=np.float64)
    return np.concatenate([t[..., :3, 3], matrix_to_axis_angle(t[..., :3, :3])], axis=-1)


def torch_axis_angle_to_matrix(rotvec):
    """Differentiable Rodrigues in torch: [..., 3] -> [..., 3, 3] (Taylor series near 0)."""
    import torch

    theta2 = (rotvec * rotvec).sum(-1, keepdim=True)[..., None]  # [..., 1, 1]
    small = theta2 < 1e-8
    safe2 = torch.where(small, torch.ones_like(theta2), theta2)
    theta = torch.sqrt(safe2)
    a = torch.where(small, 1.0 - theta2 / 6.0, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24.0, (1.0 - torch.cos(theta)) / safe2)
    rx, ry, rz = rotvec[..., 0], rotvec[..., 1], rotvec[..., 2]
    zero = torch.zeros_like(rx)
    k = torch.stack([zero, -rz, ry, rz, zero, -rx, -ry, rx, zero], dim=-1).reshape(rotvec.shape[:-1] + (3, 3))
    eye = torch.eye(3, dtype=rotvec.dtype, device=rotvec.device)
    return eye + a * k + b * (k @ k)


def json_floats(values) -> list:
    """float32 values as nested lists of Python floats whose repr is the shortest decimal that reads back
    (decimal -> f64 -> f32, as serde_json and numpy do) as the same float32. Raises if one does not."""
    arr = np.asarray(values, dtype=np.float32)
    flat = [float(np.format_float_positional(v, unique=True, trim="-")) for v in arr.ravel()]
    if not np.array_equal(np.array(flat, dtype=np.float64).astype(np.float32), arr.ravel()):
        raise AssertionError("a value does not read back as the same float32")
    return np.array(flat, dtype=object).reshape(arr.shape).tolist()
