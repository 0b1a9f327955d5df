"""The physics behind two trajectory tasks' demonstrators: the brush's bristle pad really rides
on the table while sweeping, and the beads leave the source cup only by being poured."""

import numpy as np

import fmimic_sim as fs
from fmimic_sim.control import run
from fmimic_sim.tasks import pour_cup_to_cup, sweep_table


def _run_labelled(ep, on_control):
    """Runs the demonstrator, calling on_control(ep, label) after every control step."""
    label = {"now": ""}

    def demo():
        for seg in ep.task.demonstrate(ep, ep.demo_rng):
            label["now"] = seg.label
            yield seg

    run(ep, demo(), on_control=lambda e: on_control(e, label["now"]))


def _touching(model, data, g1: int, g2: int) -> bool:
    return any({data.contact[i].geom1, data.contact[i].geom2} == {g1, g2} for i in range(data.ncon))


def test_sweep_pad_rides_on_the_table():
    for variant in sweep_table.VARIANTS:
        for seed in range(3):
            ep = fs.reset("sweep_table", seed, variant)
            pad, table = ep.model.geom("brush_bristles").id, ep.model.geom("table_top").id
            z, touch = [], []

            def watch(e, label):
                if label == "stroke":
                    z.append(e.data.site("brush_tip").xpos[2])
                    touch.append(_touching(e.model, e.data, pad, table))

            _run_labelled(ep, watch)
            assert ep.success(), f"{variant} seed {seed}"
            assert len(z) > 100
            # It skims: in contact most of the time, never more than a millimetre off the table.
            assert np.max(np.abs(z)) < 0.001, f"{variant} seed {seed}: pad height up to {np.max(z):.4f} m"
            assert np.mean(touch) > 0.7, f"{variant} seed {seed}: pad touches the table {np.mean(touch):.0%}"


def test_beads_leave_the_source_cup_only_when_poured():
    for variant in pour_cup_to_cup.VARIANTS:
        ep = fs.reset("pour_cup_to_cup", 0, variant)
        beads = pour_cup_to_cup._beads(ep.model)
        first_out = {}

        def watch(e, label):
            b = e.model.body("source_cup").id
            loc = (e.data.xpos[beads] - e.data.xpos[b]) @ e.data.xmat[b].reshape(3, 3)
            out = np.hypot(loc[:, 0], loc[:, 1]) > 0.03
            if out.any() and "label" not in first_out:
                first_out["label"] = label

        _run_labelled(ep, watch)
        assert ep.success()
        assert first_out.get("label") in ("tilt", "pour"), first_out


def test_a_hovering_brush_leaves_the_chips():
    """The crumbs really need the pad on the table: a brush 13 mm up misses the flat chips."""
    fails = sum(not fs.demonstrate(fs.reset("sweep_table", seed, "unseen", {"press_m": -0.013})) for seed in range(3))
    assert fails == 3
