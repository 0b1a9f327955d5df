"""Demonstrator building blocks: TCP-pose segments and the loop that executes them.

A demonstrator is a generator of `Segment`s. The runner interpolates each segment (minimum-jerk
in position, slerp in rotation, linear in width), adds the segment's smooth path noise, and
drives the gripper's position actuators through `Episode.step`. Between segments the generator
may read the simulation state (closed-loop corrections, e.g. the peg's pose in the grasp).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from .spatial import slerp


@dataclass
class Segment:
    duration: float
    pos: np.ndarray | None = None  # end TCP position, world frame (None: keep)
    rot: np.ndarray | None = None  # end TCP rotation (None: keep)
    width: float | None = None  # end finger opening (None: keep)
    # Optional explicit path s ∈ [0, 1] → (pos, rot); overrides interpolation (spirals, arcs).
    path: Callable[[float], tuple[np.ndarray, np.ndarray]] | None = None
    wobble: np.ndarray | None = None  # (3, 3) sine coefficients of the path noise, metres
    label: str = ""


def min_jerk(s: float) -> float:
    return s * s * s * (10 - 15 * s + 6 * s * s)


def wobble(rng: np.random.Generator, amplitude: float) -> np.ndarray:
    """Coefficients of a smooth random path offset Σ_k c_k sin(kπs), zero at both ends."""
    return rng.normal(0.0, amplitude, size=(3, 3)) / np.array([[1.0], [2.0], [3.0]])


def _wobble_at(c: np.ndarray, s: float) -> np.ndarray:
    k = np.arange(1, 4)
    return (np.sin(k * np.pi * s)[:, None] * c).sum(axis=0)


def run(ep, demo: Iterator[Segment], on_control: Callable | None = None, hold_s: float = 0.3) -> float:
    """Executes a demonstrator on an episode; returns the simulated time at the end.

    `on_control(ep)` is called after every control step (the recorder renders from it).
    """
    dt = ep.control_dt
    for seg in demo:
        p0, R0, w0 = ep.target_pos.copy(), ep.target_rot.copy(), ep.target_width
        p1 = p0 if seg.pos is None else np.asarray(seg.pos, dtype=float)
        R1 = R0 if seg.rot is None else np.asarray(seg.rot, dtype=float)
        w1 = w0 if seg.width is None else float(seg.width)
        n = max(1, int(round(seg.duration / dt)))
        for k in range(1, n + 1):
            s = k / n
            if seg.path is not None:
                p, R = seg.path(s)
            else:
                a = min_jerk(s)
                p = p0 + (p1 - p0) * a
                R = slerp(R0, R1, a)
            if seg.wobble is not None:
                p = p + _wobble_at(seg.wobble, s)
            ep.step(p, R, w0 + (w1 - w0) * s)
            if on_control is not None:
                on_control(ep)
    for _ in range(int(round(hold_s / dt))):
        ep.step(ep.target_pos, ep.target_rot, ep.target_width)
        if on_control is not None:
            on_control(ep)
    return float(ep.data.time)


def hold(ep, seconds: float, on_control: Callable | None = None) -> None:
    """A do-nothing policy: keeps the gripper's present targets for `seconds`."""
    for _ in range(int(round(seconds / ep.control_dt))):
        ep.step(ep.target_pos, ep.target_rot, ep.target_width)
        if on_control is not None:
            on_control(ep)
