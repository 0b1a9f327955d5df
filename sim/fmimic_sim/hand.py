"""Synthetic hand keypoints: 21 joints in MediaPipe order, posed around the gripper so that the
thumb tip lies on the right finger pad and the index tip on the left finger pad (the paper's
thumb/index rule recovers the gripper pose from these two and the wrist)."""

from __future__ import annotations

import numpy as np

NAMES = (
    "wrist",
    "thumb_cmc", "thumb_mcp", "thumb_ip", "thumb_tip",
    "index_mcp", "index_pip", "index_dip", "index_tip",
    "middle_mcp", "middle_pip", "middle_dip", "middle_tip",
    "ring_mcp", "ring_pip", "ring_dip", "ring_tip",
    "pinky_mcp", "pinky_pip", "pinky_dip", "pinky_tip",
)


def keypoints_in_tcp(width: float) -> np.ndarray:
    """21 × 3 points in the TCP frame (z approach, y closing axis; left finger at +y)."""
    h = width / 2
    pts = [
        (0.0, 0.0, -0.13),
        (0.018, -0.02, -0.105), (0.02, -0.035, -0.075), (0.012, -(h + 0.012), -0.035), (0.0, -h, 0.0),
        (0.0, 0.025, -0.08), (0.0, h + 0.022, -0.05), (0.0, h + 0.012, -0.024), (0.0, h, 0.0),
    ]
    for x in (-0.02, -0.036, -0.05):  # middle, ring, pinky: curled into the palm
        pts += [(x, 0.02, -0.078), (x, 0.045, -0.058), (x, 0.04, -0.04), (x, 0.026, -0.045)]
    return np.array(pts)


def keypoints(camera_from_tcp: np.ndarray, width: float) -> np.ndarray:
    """21 × 3 points in the camera frame."""
    p = keypoints_in_tcp(width)
    return p @ camera_from_tcp[:3, :3].T + camera_from_tcp[:3, 3]
