"""fmimic simulation: MuJoCo task suite, scripted demonstrator and MCAP demo recorder."""

import os

# Headless rendering by default (set before mujoco is imported; a caller may choose egl/glfw).
os.environ.setdefault("MUJOCO_GL", "osmesa")

# ruff: noqa: E402

from . import registry
from .control import Segment, hold, run
from .episode import Episode
from .errors import BadConfigError, BadSeedError, SimError, UnknownTaskError, UnknownVariantError


def reset(task: str, seed: int, variant: str = "seen", config: dict | None = None) -> Episode:
    """Builds task `task`'s randomized scene for (seed, variant)."""
    from .episode import reset as _reset

    return _reset(registry.get(task), seed, variant, config)


def demonstrate(ep: Episode, on_control=None) -> bool:
    """Runs the task's scripted demonstrator on the episode; returns the success predicate."""
    run(ep, ep.task.demonstrate(ep, ep.demo_rng), on_control=on_control)
    return ep.success()


__all__ = [
    "BadConfigError", "BadSeedError", "Episode", "Segment", "SimError", "UnknownTaskError",
    "UnknownVariantError", "demonstrate", "hold", "registry", "reset", "run",
]
