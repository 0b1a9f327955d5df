"""Camera rendering: colour, depth and instance masks from one scene update.

Frames: the `camera` frame of recordings is the optical convention (x right, y down, z forward).
MuJoCo cameras look along their -z with y up, so world_from_camera = world_from_mjcam · diag(1,-1,-1).
"""

from __future__ import annotations

import mujoco
import numpy as np

from .spatial import quat_from_mat

MJCAM_FROM_OPTICAL = np.diag([1.0, -1.0, -1.0])


class Camera:
    """Renders the model's `camera` with intrinsics K (pixel centres at integer coordinates)."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int, mask_of_geom: np.ndarray):
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        self.model = model
        self.cam_id = model.camera("camera").id
        self.width, self.height = width, height
        self.renderer = mujoco.Renderer(model, height=height, width=width)
        self.mask_of_geom = mask_of_geom  # geom id → mask id
        fovy = np.radians(model.cam_fovy[self.cam_id])
        f = (height / 2) / np.tan(fovy / 2)
        self.K = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1.0]])

    def set_world_from_camera(self, data, pos, R_optical) -> None:
        """Moves the camera (a world camera: model cam_pos/cam_quat are world coordinates)."""
        self.model.cam_pos[self.cam_id] = pos
        self.model.cam_quat[self.cam_id] = quat_from_mat(R_optical @ MJCAM_FROM_OPTICAL)
        mujoco.mj_camlight(self.model, data)

    def world_from_camera(self, data) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = data.cam_xmat[self.cam_id].reshape(3, 3) @ MJCAM_FROM_OPTICAL
        T[:3, 3] = data.cam_xpos[self.cam_id]
        return T

    def render(self, data) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rgb uint8 H×W×3, depth metres float32 H×W with 0 = invalid, mask uint16 H×W)."""
        r = self.renderer
        r.update_scene(data, camera=self.cam_id)
        rgb = r.render().copy()
        r.enable_depth_rendering()
        depth = r.render().astype(np.float32)
        r.disable_depth_rendering()
        r.enable_segmentation_rendering()
        seg = r.render()
        r.disable_segmentation_rendering()
        far = self.model.stat.extent * self.model.vis.map.zfar
        depth[(depth <= 0) | (depth >= 0.999 * far)] = 0.0
        ids, types = seg[..., 0], seg[..., 1]
        is_geom = (types == int(mujoco.mjtObj.mjOBJ_GEOM)) & (ids >= 0)
        mask = np.zeros(ids.shape, dtype=np.uint16)
        mask[is_geom] = self.mask_of_geom[ids[is_geom]]
        return rgb, depth, mask

    def close(self) -> None:
        self.renderer.close()
