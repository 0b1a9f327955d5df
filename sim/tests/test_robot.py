"""The floating gripper is stable: it holds a pose without drift and settles after a move."""

import mujoco
import numpy as np

import fmimic_sim as fs
from fmimic_sim import robot
from fmimic_sim.control import Segment, hold, run
from fmimic_sim.spatial import rot_x, rot_z


def _pose_error(ep):
    p, R = ep.tcp()
    dR = ep.target_rot.T @ R
    angle = np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1))
    return np.linalg.norm(p - ep.target_pos), angle


def test_holds_pose_without_drift():
    ep = fs.reset("reach_target", 0, "seen")
    p0, _ = ep.tcp()
    hold(ep, 3.0)
    p1, _ = ep.tcp()
    assert np.all(np.isfinite(ep.data.qpos))
    assert np.linalg.norm(p1 - p0) < 1e-3
    dpos, dang = _pose_error(ep)
    assert dpos < 2e-3 and dang < 0.01
    assert np.abs(ep.data.qvel[ep.gripper.qvel]).max() < 1e-2


def test_settles_after_a_large_move():
    for timestep in (0.002, 0.004):
        ep = fs.reset("reach_target", 1, "seen", {"timestep": timestep})
        goal_R = rot_z(1.4) @ rot_x(0.5) @ robot.R_HAND
        run(ep, iter([Segment(1.0, pos=[0.15, -0.1, 0.2], rot=goal_R, width=0.02)]), hold_s=1.0)
        assert np.all(np.isfinite(ep.data.qpos))
        dpos, dang = _pose_error(ep)
        assert dpos < 2e-3, dpos
        assert dang < 0.01, dang
        assert abs(robot.width(ep.data, ep.gripper) - 0.02) < 1e-3
        assert np.abs(ep.data.qvel).max() < 1e-2


def test_fast_yaw_spin_stays_stable():
    ep = fs.reset("reach_target", 2, "seen")
    segs = [Segment(0.3, rot=rot_z(a) @ robot.R_HAND) for a in np.linspace(0.5, 6.0, 12)]
    run(ep, iter(segs), hold_s=0.5)
    assert np.all(np.isfinite(ep.data.qpos))
    assert np.abs(ep.data.qvel).max() < 0.05


def test_sensors_read_contact_and_weight():
    ep = fs.reset("pick_up_cup", 0, "seen")
    d = ep.data
    touch = d.sensordata[list(ep.gripper.touch_adr)]
    assert np.all(touch == 0)
    fs.demonstrate(ep)
    touch = d.sensordata[list(ep.gripper.touch_adr)]
    assert np.all(touch > 1.0), touch  # the lifted cup is squeezed by both fingers
    force = d.sensordata[ep.gripper.force_adr:ep.gripper.force_adr + 3]
    assert np.all(np.isfinite(force)) and np.linalg.norm(force) > 1.0
    mujoco.mj_forward(ep.model, d)
