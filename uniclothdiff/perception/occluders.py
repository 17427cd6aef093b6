"""Arm-like occluders: a robot or human forearm and hand blocking part of a camera's view.

Real observations are taken while a gripper or hand is over the cloth; a randomised pair of
boxes on the line of sight reproduces the holes that leaves in the segmented depth.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from . import exact

_FOREARM_SIZE_M = np.array([0.30, 0.07, 0.07])
_HAND_SIZE_M = np.array([0.10, 0.09, 0.04])


def _frame_along(direction: np.ndarray) -> np.ndarray:
    """Rotation whose local x is direction and local y is horizontal."""
    x = direction / exact.norm(direction)
    y = np.cross([0.0, 0.0, 1.0], x)
    if exact.norm(y) < 1e-9:
        y = np.array([0.0, 1.0, 0.0])
    y /= exact.norm(y)
    return np.stack([x, y, np.cross(x, y)], axis=1)


def _box_row(position, R, size) -> np.ndarray:
    q = Rotation.from_matrix(R).as_quat(scalar_first=True)
    return np.r_[0.0, position, q, np.asarray(size) / 2.0]


def arm_occluder(rng: np.random.Generator, camera_position, cloth_centre, table_half=(0.6, 0.4),
                 fraction=(0.3, 0.6), lateral_m: float = 0.02, pitch_deg=(15.0, 35.0),
                 size_jitter: float = 0.1) -> np.ndarray:
    """(2, 11) box rows [forearm, hand]: a hand on the camera's line of sight, the forearm toward the table edge.

    The table is taken as centred at the world origin with the given xy half extents.
    """
    cam = np.asarray(camera_position, dtype=np.float64)
    centre = np.asarray(cloth_centre, dtype=np.float64)
    sight = cam - centre
    dist = exact.norm(sight)
    if dist < 1e-9:
        raise ValueError("camera and cloth centre coincide")
    sight /= dist
    # Offset the hand in the plane across the line of sight so it covers a different patch each time.
    side = exact.perpendicular_basis(sight)  # not an SVD: LAPACK's basis depends on the host's kernels
    offset = exact.matmul(rng.uniform(-lateral_m, lateral_m, size=(1, 2)), side)[0] if lateral_m > 0 else np.zeros(3)
    hand = centre + rng.uniform(*fraction) * dist * sight + offset

    # The arm reaches in from the nearest table edge; pick that edge and the point on it closest to the hand.
    half = np.asarray(table_half, dtype=np.float64)
    xy = hand[:2]
    gaps = np.r_[half - xy, half + xy]  # distances to the +x, +y, -x, -y edges
    k = int(np.argmin(gaps))
    edge = np.clip(xy, -half, half)
    edge[k % 2] = half[k % 2] * (1.0 if k < 2 else -1.0)
    horiz = edge - xy
    if exact.norm(horiz) < 1e-6:
        horiz = np.array([np.cos(a := rng.uniform(0, 2 * np.pi)), np.sin(a)])
    horiz /= exact.norm(horiz)
    pitch = np.radians(rng.uniform(*pitch_deg))
    along = np.r_[horiz * np.cos(pitch), np.sin(pitch)]  # rising from hand to elbow

    scale_hand = 1.0 + rng.uniform(-size_jitter, size_jitter, size=3)
    scale_arm = 1.0 + rng.uniform(-size_jitter, size_jitter, size=3)
    hand_size, arm_size = _HAND_SIZE_M * scale_hand, _FOREARM_SIZE_M * scale_arm
    R = _frame_along(along)
    forearm = hand + along * (hand_size[0] + arm_size[0]) / 2.0
    return np.stack([_box_row(forearm, R, arm_size), _box_row(hand, R, hand_size)])
