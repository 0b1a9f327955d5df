"""Every registered task and variant: reset over 20 seeds, the demonstrator succeeds in at least
95% of them, and a do-nothing policy never satisfies the success predicate. No rendering."""

import numpy as np
import pytest

import fmimic_sim as fs
from fmimic_sim import registry
from fmimic_sim.control import hold

SEEDS = range(20)
CASES = [(name, v) for name, m in registry.TASKS.items() for v in m.VARIANTS]


@pytest.mark.parametrize("task,variant", CASES)
def test_demonstrator_succeeds(task, variant):
    failures = []
    for seed in SEEDS:
        ep = fs.reset(task, seed, variant)
        assert np.all(np.isfinite(ep.data.qpos))
        assert not ep.success(), f"{task}/{variant} seed {seed} succeeds at reset"
        if not fs.demonstrate(ep):
            failures.append(seed)
        assert np.all(np.isfinite(ep.data.qpos)), f"{task}/{variant} seed {seed}: NaN"
    assert len(failures) <= len(SEEDS) // 20, f"{task}/{variant}: demonstrator failed on seeds {failures}"


@pytest.mark.parametrize("task,variant", CASES)
def test_do_nothing_fails(task, variant):
    for seed in SEEDS:
        ep = fs.reset(task, seed, variant)
        hold(ep, 1.0)
        assert not ep.success(), f"{task}/{variant} seed {seed}: do-nothing succeeded"


@pytest.mark.parametrize("task", list(registry.TASKS))
def test_reset_is_seeded(task):
    a = fs.reset(task, 3, "seen")
    b = fs.reset(task, 3, "seen")
    c = fs.reset(task, 4, "seen")
    np.testing.assert_array_equal(a.data.qpos, b.data.qpos)
    np.testing.assert_array_equal(a.model.geom_rgba, b.model.geom_rgba)
    assert a.model.nbody == b.model.nbody
    differs = (a.data.qpos.shape != c.data.qpos.shape or not np.allclose(a.data.qpos, c.data.qpos)
               or a.model.geom_pos.shape != c.model.geom_pos.shape
               or not np.allclose(a.model.body_pos, c.model.body_pos))
    assert differs


def test_bad_input_is_refused():
    with pytest.raises(fs.UnknownTaskError, match="no_such_task"):
        fs.reset("no_such_task", 0, "seen")
    with pytest.raises(fs.BadSeedError):
        fs.reset("reach_target", -1, "seen")
    with pytest.raises(fs.BadSeedError):
        fs.reset("reach_target", 1.5, "seen")
    with pytest.raises(fs.UnknownVariantError, match="sideways"):
        fs.reset("reach_target", 0, "sideways")
    with pytest.raises(fs.BadConfigError, match="bogus"):
        fs.reset("reach_target", 0, "seen", {"bogus": 1})


def test_every_task_module_has_the_task_interface():
    for m in registry.TASKS.values():
        assert isinstance(m.default_config(), dict)
        assert m.VARIANTS == ("seen", "unseen")
        for f in ("build", "success", "demonstrate"):
            assert callable(getattr(m, f))
        assert m.TEXT


def test_peg_is_blocked_by_an_undersized_hole():
    """The hole really constrains the peg: with negative clearance the same demo fails."""
    ep = fs.reset("peg_insertion", 0, "seen", {"clearance_m": -0.001, "shape": "star"})
    assert not fs.demonstrate(ep)
    assert ep.body_pose("peg")[0][2] > 0.02  # resting on the board's top
