"""Demonstrator moves shared by tasks, with human-like variation (speed, path noise)."""

from __future__ import annotations

import numpy as np

from .. import robot
from ..control import Segment, wobble
from ..spatial import rot_z


def down(yaw: float) -> np.ndarray:
    """TCP rotation pointing straight down; the finger closing axis is (sin yaw, -cos yaw, 0)."""
    return rot_z(yaw) @ robot.R_HAND


def closing_yaw(direction_xy, current_yaw: float = 0.0) -> float:
    """Yaw whose finger closing axis is ±direction_xy, the one nearest current_yaw."""
    a = float(np.arctan2(direction_xy[0], -direction_xy[1]))
    cands = [a + k * np.pi for k in range(-3, 4)]
    return min(cands, key=lambda c: abs(c - current_yaw))


class Human:
    """Per-demo style: a speed factor and path-noise amplitude, re-jittered per segment."""

    def __init__(self, rng: np.random.Generator, noise_m: float = 0.006):
        self.rng = rng
        self.speed = float(rng.uniform(0.8, 1.25))
        self.noise = noise_m

    def t(self, seconds: float) -> float:
        return seconds / self.speed * float(self.rng.uniform(0.9, 1.1))

    def transit(self, seconds: float, pos, rot=None, width=None, label: str = "") -> Segment:
        """A free-space move: full path noise."""
        return Segment(self.t(seconds), pos=pos, rot=rot, width=width,
                       wobble=wobble(self.rng, self.noise), label=label)

    def fine(self, seconds: float, pos=None, rot=None, width=None, label: str = "") -> Segment:
        """A move near contact: no path noise."""
        return Segment(self.t(seconds), pos=pos, rot=rot, width=width, label=label)

    def jitter(self, scale: float) -> float:
        return float(self.rng.uniform(-scale, scale))


def pick(h: Human, pos_xy, grasp_z: float, yaw: float, open_w: float, close_w: float,
         approach_h: float = 0.12, lift_h: float = 0.12):
    """Approach from above, descend, close, lift. Yields segments."""
    R = down(yaw)
    above = np.array([pos_xy[0], pos_xy[1], grasp_z + approach_h])
    yield h.transit(1.2, above, R, open_w, label="approach")
    yield h.fine(0.8, np.array([pos_xy[0], pos_xy[1], grasp_z]), R, open_w, label="descend")
    yield h.fine(0.5, width=close_w, label="close")
    yield h.fine(0.2, label="squeeze")
    yield h.fine(0.8, np.array([pos_xy[0], pos_xy[1], grasp_z + lift_h]), label="lift")


def release_and_retreat(h: Human, up: float = 0.1, open_w: float = robot.MAX_WIDTH):
    yield h.fine(0.4, width=open_w, label="release")
    yield h.fine(0.6, pos=None, label="wait")


def retreat_to(h: Human, pos, rot=None):
    yield h.transit(0.8, pos, rot, label="retreat")
