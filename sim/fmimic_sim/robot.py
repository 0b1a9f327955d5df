"""Floating parallel-jaw gripper (Franka-hand-like): 6-DoF pose + two fingers, position control.

Kinematics: three world-axis slides (x, y, z) then yaw (z), pitch (y), roll (x) hinges, all in
the body `gripper`, whose origin is the grasp centre (TCP). The hand hangs below it rotated by
Rx(pi), so at zero joint angles the fingers point down. The TCP frame (site `gripper_tcp`):
z = approach direction (palm → fingertips), y = finger closing axis, x = z × y... right-handed.

Stability (see NOTES): rotational joints carry armature, damping is joint damping (implicit in
MuJoCo's Euler integrator), gravity is compensated on the gripper bodies.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from .mjcf import Scene, rgba, sub
from .spatial import rot_x

SLIDE_JOINTS = ("gripper_x", "gripper_y", "gripper_z")
HINGE_JOINTS = ("gripper_yaw", "gripper_pitch", "gripper_roll")
FINGER_JOINTS = ("gripper_left_finger", "gripper_right_finger")
ARM_JOINTS = SLIDE_JOINTS + HINGE_JOINTS
# R_tcp = R_joints @ R_HAND: the hand is mounted upside down on the joint body.
R_HAND = rot_x(np.pi)

MAX_WIDTH = 0.08  # m, finger opening
FINGER_LENGTH = 0.05
FINGER_THICKNESS = 0.012
FINGER_DEPTH = 0.02  # along TCP x
FINGER_TIP = 0.015  # fingertips lie this far past the TCP along the approach axis
PALM_HALF = (0.03, 0.055, 0.015)
FLANGE_RADIUS, FLANGE_HALF_H = 0.035, 0.02
PALM_BOTTOM = FINGER_TIP - FINGER_LENGTH  # z of the palm's finger side in the TCP frame
HOME_POS = np.array([0.0, 0.0, 0.32])

SLIDE_KP, SLIDE_DAMPING = 3000.0, 110.0
HINGE_KP, HINGE_DAMPING, HINGE_ARMATURE = 150.0, 4.0, 0.03
FINGER_KP, FINGER_DAMPING, FINGER_FORCE = 600.0, 8.0, 30.0


def add_gripper(scene: Scene, color=(0.85, 0.85, 0.88)) -> None:
    """Adds the gripper, its actuators and sensors to the scene."""
    body = sub(scene.worldbody, "body", name="gripper", pos=[0, 0, 0], gravcomp=1)
    sub(body, "inertial", pos=[0, 0, 0], mass=0.1, diaginertia=[1e-4, 1e-4, 1e-4])
    for j, axis in zip(SLIDE_JOINTS, ([1, 0, 0], [0, 1, 0], [0, 0, 1])):
        sub(body, "joint", name=j, type="slide", axis=axis, damping=SLIDE_DAMPING, armature=0.2,
            limited="false")
    for j, axis in zip(HINGE_JOINTS, ([0, 0, 1], [0, 1, 0], [1, 0, 0])):
        sub(body, "joint", name=j, type="hinge", axis=axis, damping=HINGE_DAMPING,
            armature=HINGE_ARMATURE, limited="false")
    # TCP site: quaternion of Rx(pi) is (0, 1, 0, 0).
    sub(body, "site", name="gripper_tcp", pos=[0, 0, 0], quat=[0, 1, 0, 0], size=[0.005], rgba=[1, 0, 0, 0])
    hand = sub(body, "body", name="gripper_hand", quat=[0, 1, 0, 0], gravcomp=1)
    sub(hand, "inertial", pos=[0, 0, PALM_BOTTOM - 0.03], mass=0.6, diaginertia=[1.5e-3, 1e-3, 1e-3])
    c = rgba(color)
    palm_z = PALM_BOTTOM - PALM_HALF[2]
    sub(hand, "geom", name="gripper_palm", type="box", pos=[0, 0, palm_z], size=PALM_HALF, rgba=c, mass=0)
    sub(hand, "geom", name="gripper_flange", type="cylinder", pos=[0, 0, palm_z - PALM_HALF[2] - FLANGE_HALF_H],
        size=[FLANGE_RADIUS, FLANGE_HALF_H], rgba=[0.3, 0.3, 0.32, 1], mass=0)
    sub(hand, "site", name="gripper_wrist", pos=[0, 0, palm_z - PALM_HALF[2] - 0.04], size=[0.01])
    for j, side in zip(FINGER_JOINTS, (1, -1)):
        name = j.replace("_finger", "")
        f = sub(hand, "body", name=f"{name}_finger_body", gravcomp=1)
        sub(f, "inertial", pos=[0, side * 0.01, 0], mass=0.05, diaginertia=[1e-5, 1e-5, 1e-5])
        sub(f, "joint", name=j, type="slide", axis=[0, side, 0], range=[0, MAX_WIDTH / 2],
            damping=FINGER_DAMPING, armature=0.05)
        zc = FINGER_TIP - FINGER_LENGTH / 2
        sub(f, "geom", name=f"{name}_finger", type="box",
            pos=[0, side * FINGER_THICKNESS / 2, zc],
            size=[FINGER_DEPTH / 2, FINGER_THICKNESS / 2, FINGER_LENGTH / 2],
            rgba=[0.2, 0.2, 0.22, 1], friction=[1.5, 0.01, 0.0002], condim=4, mass=0)
        sub(f, "site", name=f"{name}_pad", type="box", pos=[0, side * 0.001, zc],
            size=[FINGER_DEPTH / 2 + 0.001, 0.003, FINGER_LENGTH / 2 + 0.001], rgba=[0, 0, 0, 0])
        sub(scene.sensor, "touch", name=f"{name}_touch", site=f"{name}_pad")
    sub(scene.sensor, "force", name="gripper_wrist_force", site="gripper_wrist")
    sub(scene.sensor, "torque", name="gripper_wrist_torque", site="gripper_wrist")
    for j in SLIDE_JOINTS:
        sub(scene.actuator, "position", name=f"{j}_act", joint=j, kp=SLIDE_KP, forcerange=[-150, 150])
    for j in HINGE_JOINTS:
        sub(scene.actuator, "position", name=f"{j}_act", joint=j, kp=HINGE_KP, forcerange=[-25, 25])
    for j in FINGER_JOINTS:
        sub(scene.actuator, "position", name=f"{j}_act", joint=j, kp=FINGER_KP,
            forcerange=[-FINGER_FORCE, FINGER_FORCE], ctrlrange=[0, MAX_WIDTH / 2])


@dataclass(frozen=True)
class GripperIndex:
    """Addresses of the gripper's joints, actuators and sensors in a compiled model."""

    qpos: np.ndarray  # 8 qpos addresses: x y z yaw pitch roll left right
    qvel: np.ndarray
    act: np.ndarray  # 8 actuator ids, same order
    tcp_site: int
    touch_adr: tuple[int, int]
    force_adr: int
    torque_adr: int
    body_ids: frozenset[int]

    @staticmethod
    def of(model: mujoco.MjModel) -> "GripperIndex":
        names = ARM_JOINTS + FINGER_JOINTS
        jids = [model.joint(n).id for n in names]
        bodies = {model.body("gripper").id}
        for b in range(model.nbody):
            p = b
            while p != 0:
                if p in bodies:
                    bodies.add(b)
                    break
                p = model.body_parentid[p]
        return GripperIndex(
            qpos=np.array([model.jnt_qposadr[j] for j in jids]),
            qvel=np.array([model.jnt_dofadr[j] for j in jids]),
            act=np.array([model.actuator(f"{n}_act").id for n in names]),
            tcp_site=model.site("gripper_tcp").id,
            touch_adr=(model.sensor("gripper_left_touch").adr[0], model.sensor("gripper_right_touch").adr[0]),
            force_adr=int(model.sensor("gripper_wrist_force").adr[0]),
            torque_adr=int(model.sensor("gripper_wrist_torque").adr[0]),
            body_ids=frozenset(bodies),
        )


def joint_targets(pos, R_tcp, width: float, current: np.ndarray | None = None) -> np.ndarray:
    """Joint-space target (8 values) for a TCP pose and finger opening.

    R_joints = Rz(yaw) Ry(pitch) Rx(roll) = R_tcp R_HAND^T; yaw and roll are unwrapped to the
    values nearest `current` (the present joint targets) so the gripper never spins a full turn.
    """
    R = np.asarray(R_tcp) @ R_HAND.T
    pitch = -np.arcsin(np.clip(R[2, 0], -1.0, 1.0))
    yaw = np.arctan2(R[1, 0], R[0, 0])
    roll = np.arctan2(R[2, 1], R[2, 2])
    if current is not None:
        yaw = current[3] + (yaw - current[3] + np.pi) % (2 * np.pi) - np.pi
        roll = current[5] + (roll - current[5] + np.pi) % (2 * np.pi) - np.pi
    half = float(np.clip(width, 0.0, MAX_WIDTH)) / 2
    return np.array([pos[0], pos[1], pos[2], yaw, pitch, roll, half, half])


def set_pose(model, data, idx: GripperIndex, pos, R_tcp, width: float) -> None:
    """Puts the gripper at a pose with matching actuator targets (used only at reset)."""
    q = joint_targets(pos, R_tcp, width)
    data.qpos[idx.qpos] = q
    data.qvel[idx.qvel] = 0
    data.ctrl[idx.act] = q


def tcp_pose(data, idx: GripperIndex) -> tuple[np.ndarray, np.ndarray]:
    """World pose of the grasp centre: (position, rotation matrix)."""
    return data.site_xpos[idx.tcp_site].copy(), data.site_xmat[idx.tcp_site].reshape(3, 3).copy()


def width(data, idx: GripperIndex) -> float:
    return float(data.qpos[idx.qpos[6]] + data.qpos[idx.qpos[7]])


def finger_openings(data, idx: GripperIndex) -> tuple[float, float]:
    """How far the left (+y) and the right (−y) finger stand off the closing axis (their sum is
    `width`)."""
    return float(data.qpos[idx.qpos[6]]), float(data.qpos[idx.qpos[7]])


def geometry_description() -> dict:
    """Gripper geometry for recordings (TCP frame, metres)."""
    return {
        "type": "parallel_jaw",
        "max_width_m": MAX_WIDTH,
        "finger_length_m": FINGER_LENGTH,
        "finger_thickness_m": FINGER_THICKNESS,
        "finger_depth_m": FINGER_DEPTH,
        "fingertip_offset_m": FINGER_TIP,
        "palm_half_extents_m": list(PALM_HALF),
        "palm_bottom_z_m": PALM_BOTTOM,
        "flange_radius_m": FLANGE_RADIUS,
        "flange_half_height_m": FLANGE_HALF_H,
        "flange_centre_z_m": PALM_BOTTOM - 2 * PALM_HALF[2] - FLANGE_HALF_H,
        "frame": "tcp: origin at the grasp centre, z along the approach (palm to fingertips), "
        "y along the finger closing axis",
    }
