"""Episodes: `reset(task, seed, variant)` builds a randomized scene; `Episode.step` applies a
gripper target (TCP pose + opening) for one control period.

reset is a pure function of (task, seed, variant, config): the same arguments give the same
model and initial state. step advances the episode's MuJoCo data in place (CPU MuJoCo); it
reads no global state.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from types import ModuleType

import mujoco
import numpy as np

from . import robot
from .errors import BadConfigError, BadSeedError, UnknownVariantError
from .mjcf import Scene, sub
from .spatial import rot_z

CONTROL_DT = 0.01
CAMERA_POS = np.array([0.62, 0.0, 0.52])
CAMERA_TARGET = np.array([0.0, 0.0, 0.0])
TABLE_HALF = (0.45, 0.6, 0.02)


@dataclass
class Episode:
    task: ModuleType
    variant: str
    seed: int
    config: dict
    model: mujoco.MjModel
    data: mujoco.MjData
    gripper: robot.GripperIndex
    objects: list[str]
    demo_rng: np.random.Generator
    target_pos: np.ndarray = field(default_factory=lambda: robot.HOME_POS.copy())
    target_rot: np.ndarray = field(default_factory=lambda: robot.R_HAND.copy())
    target_width: float = robot.MAX_WIDTH
    control_dt: float = CONTROL_DT

    @property
    def substeps(self) -> int:
        return max(1, int(round(self.control_dt / self.model.opt.timestep)))

    def step(self, pos, rot, width: float) -> None:
        """Sets the gripper target and advances one control period."""
        self.target_pos = np.asarray(pos, dtype=float).copy()
        self.target_rot = np.asarray(rot, dtype=float).copy()
        self.target_width = float(width)
        q = robot.joint_targets(pos, rot, width, current=self.data.ctrl[self.gripper.act])
        self.data.ctrl[self.gripper.act] = q
        observe = getattr(self.task, "observe", None)
        for _ in range(self.substeps):
            mujoco.mj_step(self.model, self.data)
        if observe is not None:
            observe(self.model, self.data)

    def success(self) -> bool:
        return bool(self.task.success(self.model, self.data))

    def body_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        b = self.model.body(name).id
        return self.data.xpos[b].copy(), self.data.xmat[b].reshape(3, 3).copy()

    def site_pos(self, name: str) -> np.ndarray:
        return self.data.site(name).xpos.copy()

    def tcp(self) -> tuple[np.ndarray, np.ndarray]:
        return robot.tcp_pose(self.data, self.gripper)


def _camera_xyaxes(pos: np.ndarray, target: np.ndarray) -> np.ndarray:
    f = target - pos
    f /= np.linalg.norm(f)
    x = np.cross(f, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(x, f)
    return np.concatenate([x, y])


def base_scene(name: str, timestep: float) -> Scene:
    """Table (object `table`, top surface at z = 0), floor, lights and the fixed camera."""
    scene = Scene(name=name, timestep=timestep)
    wb = scene.worldbody
    sub(wb, "light", pos=[0.3, -0.3, 1.6], dir=[-0.2, 0.2, -1], diffuse=[0.5, 0.5, 0.5], castshadow="false")
    sub(wb, "geom", name="floor", type="plane", pos=[0, 0, -0.75], size=[3, 3, 0.1], rgba=[0.35, 0.33, 0.3, 1])
    table = scene.add_object("table", pos=[0, 0, 0])
    sub(table, "geom", name="table_top", type="box", pos=[0, 0, -TABLE_HALF[2]], size=TABLE_HALF,
        rgba=[0.62, 0.5, 0.38, 1])
    sub(wb, "camera", name="camera", pos=CAMERA_POS, xyaxes=_camera_xyaxes(CAMERA_POS, CAMERA_TARGET), fovy=50)
    return scene


def make_rngs(task_name: str, seed: int, variant_index: int) -> tuple[np.random.Generator, np.random.Generator]:
    ss = np.random.SeedSequence([seed, variant_index, zlib.crc32(task_name.encode())])
    a, b = ss.spawn(2)
    return np.random.default_rng(a), np.random.default_rng(b)


def merged_config(task: ModuleType, overrides: dict | None) -> dict:
    cfg = task.default_config()
    for k, v in (overrides or {}).items():
        if k not in cfg:
            raise BadConfigError(task.NAME, f"unknown field {k!r}; fields: {', '.join(sorted(cfg))}")
        cfg[k] = v
    return cfg


def reset(task: ModuleType, seed: int, variant: str, config: dict | None = None) -> Episode:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise BadSeedError(seed)
    if variant not in task.VARIANTS:
        raise UnknownVariantError(task.NAME, variant, task.VARIANTS)
    cfg = merged_config(task, config)
    scene_rng, demo_rng = make_rngs(task.NAME, int(seed), task.VARIANTS.index(variant))
    scene = base_scene(task.NAME, cfg.get("timestep", 0.002))
    scene.nuserdata = int(getattr(task, "NUSERDATA", 0))
    task.build(scene, scene_rng, variant, cfg)
    robot.add_gripper(scene)
    model = scene.compile()
    data = mujoco.MjData(model)
    idx = robot.GripperIndex.of(model)
    home_rot = rot_z(float(scene_rng.uniform(-0.3, 0.3))) @ robot.R_HAND
    robot.set_pose(model, data, idx, robot.HOME_POS, home_rot, robot.MAX_WIDTH)
    init = getattr(task, "init_state", None)
    if init is not None:
        init(model, data, scene_rng, variant, cfg)
    mujoco.mj_forward(model, data)
    ep = Episode(task=task, variant=variant, seed=int(seed), config=cfg, model=model, data=data,
                 gripper=idx, objects=list(scene.objects), demo_rng=demo_rng,
                 target_pos=robot.HOME_POS.copy(), target_rot=home_rot)
    # Let objects settle onto their supports before anything is observed.
    for _ in range(int(round(0.2 / ep.control_dt))):
        ep.step(ep.target_pos, ep.target_rot, ep.target_width)
    data.time = 0.0
    if getattr(task, "NUSERDATA", 0):
        data.userdata[:] = 0
    return ep
