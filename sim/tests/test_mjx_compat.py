"""Every scene of the task suite is one MJX can simulate: `mjx.put_model` refuses geom pairs it
has no collision function for (e.g. cylinder–box), so this checks the whole suite is batchable."""

import warnings

import pytest

from fmimic_sim import registry, reset


@pytest.mark.parametrize("task", sorted(registry.TASKS))
@pytest.mark.parametrize("variant", ["seen", "unseen"])
def test_scene_is_accepted_by_mjx(task, variant):
    from mujoco import mjx

    ep = reset(task, 0, variant)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # large coplanar faces: a speed hint only
        mjx.put_model(ep.model)
