"""
One planning step per scan: local problem -> projected point -> local field -> segment.

Also holds the offline first attempt (:func:`simulate_first_attempt`): analytic scans of a
world's walls, the robot moved exactly along each segment, no physics and no ROS.
"""

from __future__ import annotations

import numpy as np


def wall_outlines(segments: np.ndarray, thickness_m: float) -> np.ndarray:
    """
    Return the (4N, 4) edges of the rectangles that the wall centre lines sweep.

    Each wall of centre line ``segments[i]`` becomes the rectangle ``thickness_m`` wide and
    ``thickness_m / 2`` longer at both ends: the box around the capsule that
    :meth:`World.clearance` measures, so a ray never passes closer to a wall than its surface.
    """
    s = np.asarray(segments, dtype=float).reshape(-1, 4)
    a, b = s[:, :2], s[:, 2:]
    along = (b - a) / np.linalg.norm(b - a, axis=1, keepdims=True) * (thickness_m / 2)
    across = np.stack([-along[:, 1], along[:, 0]], axis=1)
    corners = np.stack([a - along - across, b + along - across,
                        b + along + across, a - along + across], axis=1)  # (N, 4, 2)
    edges = np.concatenate([corners, np.roll(corners, -1, axis=1)], axis=2)
    return edges.reshape(-1, 4)


def cast_rays(edges: np.ndarray, origin_xy, angles_world: np.ndarray,
              range_max: float) -> np.ndarray:
    """Return the range [m] along each ray to the nearest edge, ``inf`` beyond ``range_max``."""
    o = np.asarray(origin_xy, dtype=float)[:2]
    d = np.stack([np.cos(angles_world), np.sin(angles_world)], axis=1)[:, None, :]  # (B, 1, 2)
    p = edges[None, :, :2] - o
    e = edges[None, :, 2:] - edges[None, :, :2]  # (1, E, 2)
    denominator = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]
    with np.errstate(divide='ignore', invalid='ignore'):
        t = (p[..., 0] * e[..., 1] - p[..., 1] * e[..., 0]) / denominator
        u = (p[..., 0] * d[..., 1] - p[..., 1] * d[..., 0]) / denominator
    valid = (np.abs(denominator) > 1e-12) & (u >= 0.0) & (u <= 1.0) & (t > 0.0)
    ranges = np.where(valid, t, np.inf).min(axis=1)
    ranges[ranges >= range_max] = np.inf
    return ranges
