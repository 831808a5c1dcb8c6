"""Head-camera rendering: RGB, depth in metres, segmentation, K and T_c^w."""

from __future__ import annotations

import os

import mujoco
import numpy as np

from llmhrc.core import RenderingUnavailableError
from llmhrc.core.camera import CameraFrame
from llmhrc.robot.sim import hsr_model

# MuJoCo cameras look along -z with y up; the OpenCV optical frame looks along +z with y down
_MJ_TO_CV = np.diag([1.0, -1.0, -1.0])


def intrinsics(width: int = hsr_model.CAMERA_WIDTH, height: int = hsr_model.CAMERA_HEIGHT) -> np.ndarray:
    """Xtion-like pinhole intrinsics (58 degrees horizontal field of view)."""
    f = (width / 2.0) / np.tan(np.radians(hsr_model.CAMERA_HFOV_DEG / 2.0))
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def open_renderer(model: mujoco.MjModel, height: int, width: int) -> mujoco.Renderer:
    """A MuJoCo offscreen renderer, or a RenderingUnavailableError that says what to install."""
    try:
        return mujoco.Renderer(model, height, width)
    except Exception as e:  # mujoco raises plain Exceptions for GL failures
        backend = os.environ.get("MUJOCO_GL", "(unset)")
        raise RenderingUnavailableError(
            f"cannot start headless rendering with MUJOCO_GL={backend}: {e}. "
            "Install EGL (apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0) "
            "or OSMesa (apt-get install libosmesa6) and set MUJOCO_GL=egl or MUJOCO_GL=osmesa "
            "before starting; `llmhrc doctor` checks this."
        ) from e


class HeadCamera:
    """Renders the ``head_rgbd`` camera of a model; create lazily, close explicitly."""

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int = hsr_model.CAMERA_WIDTH,
        height: int = hsr_model.CAMERA_HEIGHT,
        instances: dict[int, tuple[str, str]] | None = None,
    ) -> None:
        self.model = model
        self.instances = instances or {}
        self.width, self.height = width, height
        self.K = intrinsics(width, height)
        self._renderer: mujoco.Renderer | None = None
        self._cam = model.camera("head_rgbd").id

    @property
    def renderer(self) -> mujoco.Renderer:
        if self._renderer is None:
            self._renderer = open_renderer(self.model, self.height, self.width)
        return self._renderer

    def pose(self, data: mujoco.MjData) -> np.ndarray:
        """Camera-to-world transform in the OpenCV optical convention."""
        t = np.eye(4)
        t[:3, :3] = data.cam_xmat[self._cam].reshape(3, 3) @ _MJ_TO_CV
        t[:3, 3] = data.cam_xpos[self._cam]
        return t

    def frame(self, data: mujoco.MjData, *, depth: bool = True, segmentation: bool = False) -> CameraFrame:
        r = self.renderer
        r.update_scene(data, camera=self._cam)
        rgb = r.render().copy()
        dep = np.zeros((self.height, self.width), np.float32)
        if depth:
            r.enable_depth_rendering()
            r.update_scene(data, camera=self._cam)
            dep = r.render().astype(np.float32)
            r.disable_depth_rendering()
        seg = names = None
        if segmentation:
            seg, names = self.instance_segmentation(data)
        return CameraFrame(rgb, dep, self.K.copy(), self.pose(data), seg, names)

    def geom_segmentation(self, data: mujoco.MjData) -> np.ndarray:
        """(H, W) geom ids, -1 where no geom is seen."""
        r = self.renderer
        r.enable_segmentation_rendering()
        r.update_scene(data, camera=self._cam)
        raw = r.render()
        r.disable_segmentation_rendering()
        return np.where(raw[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), raw[..., 0], -1).astype(np.int32)

    def instance_segmentation(self, data: mujoco.MjData) -> tuple[np.ndarray, dict[int, tuple[str, str]]]:
        """(H, W) instance ids and id → (name, class), from the geom → instance map."""
        geoms = self.geom_segmentation(data)
        names = sorted({v for v in self.instances.values()})
        index = {v: i for i, v in enumerate(names)}
        lut = np.full(self.model.ngeom + 1, -1, np.int32)
        for g, v in self.instances.items():
            lut[g] = index[v]
        seg = lut[np.where(geoms >= 0, geoms, self.model.ngeom)]
        return seg, {i: v for v, i in index.items()}

    def render_free(
        self, data: mujoco.MjData, lookat: tuple[float, float, float], distance: float, azimuth: float, elevation: float
    ) -> np.ndarray:
        """An overview picture from a free camera (for the README and videos)."""
        cam = mujoco.MjvCamera()
        cam.lookat[:] = lookat
        cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
        self.renderer.update_scene(data, camera=cam)
        return self.renderer.render().copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class StereoCamera:
    """Renders the head's stereo pair (``hsr_model.STEREO_CAMERAS``), RGB only: the person's eyes in VR."""

    def __init__(
        self, model: mujoco.MjModel, width: int = hsr_model.CAMERA_WIDTH, height: int = hsr_model.CAMERA_HEIGHT
    ):
        self.model = model
        self.width, self.height = width, height
        self._cams = tuple(model.camera(name).id for name in hsr_model.STEREO_CAMERAS)
        self._renderer: mujoco.Renderer | None = None

    def frames(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """The left and right images, (H, W, 3) uint8 each."""
        if self._renderer is None:
            self._renderer = open_renderer(self.model, self.height, self.width)
        out = []
        for cam in self._cams:
            self._renderer.update_scene(data, camera=cam)
            out.append(self._renderer.render().copy())
        return out[0], out[1]

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
