"""The bench's three cameras: two fixed global views and a hand-eye fisheye on the gripper.

Rendering uses PyBullet's TinyRenderer (CPU, no shadows: they double its cost). The hand-eye
camera renders a wide pinhole image (`FISHEYE_RENDER_SCALE` times the output size, horizontal
half field of view `FISHEYE_PINHOLE_HALF_FOV_DEG`) and distorts it with OpenCV's fisheye
(Kannala-Brandt) model; the remap tables are computed once per env, each frame costs one
`cv2.remap`. Rays beyond the wide render's field come out black, like a fisheye's vignette.
Images are RGB uint8 (H, W, 3) at `SimConfig.image_height` x `image_width`.

`project(name, points)` maps world points to pixel coordinates of the last rendered frame, and
`pinhole(name)` gives the view and projection a camera renders with now (analysis, e.g.
segmentation masks in `sim.scenarios.visibility.target_visibility`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import pybullet as p

from sim.config import SimConfig

# Fixed cameras: eye, look-at point (world, m) and vertical field of view (deg).
GLOBAL_CAMERAS = {
    "global_front": ((1.05, 0.3, 0.72), (0.25, 0.0, 0.12), 50.0),
    "global_side": ((0.35, -0.9, 0.55), (0.35, 0.0, 0.05), 55.0),
}
# Hand-eye camera in the flange frame (z = approach): beside the gripper body, looking ahead.
HAND_EYE_POS = (0.045, 0.0, 0.03)
HAND_EYE_LOOK = (0.0, 0.0, 0.2)
FISHEYE_HALF_FOV_DEG = 62.0  # horizontal half field of the distorted output image
FISHEYE_D = (-0.02, 0.003, 0.0, 0.0)  # Kannala-Brandt k1..k4
FISHEYE_RENDER_SCALE = 1.25
FISHEYE_PINHOLE_HALF_FOV_DEG = 62.0
NEAR, FAR = 0.01, 4.0


@dataclass(frozen=True)
class Lighting:
    """TinyRenderer light settings (scenarios dim them)."""

    direction: tuple[float, float, float] = (0.4, -0.3, 1.0)
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ambient: float = 0.55
    diffuse: float = 0.5
    specular: float = 0.05


def _pinhole_projection(width: int, height: int, half_fov_h_deg: float) -> tuple[list, float]:
    """Projection matrix for a horizontal half-FOV, and the focal length in pixels."""
    t = np.tan(np.deg2rad(half_fov_h_deg))
    fov_v = np.rad2deg(2 * np.arctan(t * height / width))
    proj = p.computeProjectionMatrixFOV(fov_v, width / height, NEAR, FAR)
    return proj, (width / 2) / t


class Cameras:
    """Renders the configured cameras of one PyBullet client."""

    def __init__(self, bc, config: SimConfig, arm_id: int, flange_link: int) -> None:
        self.bc, self.config = bc, config
        self.arm_id, self.flange_link = arm_id, flange_link
        self.names = tuple(config.cameras)
        h, w = config.image_height, config.image_width
        self.size = (h, w)
        self._views: dict[str, list] = {}
        self._fixed: dict[str, tuple[list, list, float]] = {}
        for name, (eye, look, fov) in GLOBAL_CAMERAS.items():
            view = p.computeViewMatrix(eye, look, (0, 0, 1))
            proj = p.computeProjectionMatrixFOV(fov, w / h, NEAR, FAR)
            f = (h / 2) / np.tan(np.deg2rad(fov / 2))
            self._fixed[name] = (view, proj, f)
        # Hand-eye: wide pinhole render -> fisheye remap tables (once).
        self._wh = (round(w * FISHEYE_RENDER_SCALE), round(h * FISHEYE_RENDER_SCALE))
        self._wide_proj, self._wide_f = _pinhole_projection(*self._wh, FISHEYE_PINHOLE_HALF_FOV_DEG)
        self.fisheye_f = (w / 2) / np.deg2rad(FISHEYE_HALF_FOV_DEG)
        self.fisheye_K = np.array(
            [[self.fisheye_f, 0, w / 2], [0, self.fisheye_f, h / 2], [0, 0, 1]]
        )
        self._map1, self._map2 = self._fisheye_maps()

    def _fisheye_maps(self) -> tuple[np.ndarray, np.ndarray]:
        h, w = self.size
        ww, wh = self._wh
        u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        pts = np.stack([u.ravel(), v.ravel()], axis=-1)[:, None, :]  # (HW, 1, 2)
        K_wide = np.array([[self._wide_f, 0, ww / 2], [0, self._wide_f, wh / 2], [0, 0, 1]])
        D = np.array(FISHEYE_D, dtype=np.float64)
        src = cv2.fisheye.undistortPoints(pts, self.fisheye_K, D, P=K_wide)  # (HW, 1, 2)
        # Rays at or beyond 90 degrees have no pinhole image: send them off the render (black).
        theta_d = np.hypot(pts[:, 0, 0] - w / 2, pts[:, 0, 1] - h / 2) / self.fisheye_f
        src = src.reshape(h, w, 2).astype(np.float32)  # (H, W, 2)
        src[(theta_d > 1.5).reshape(h, w)] = -1.0
        return cv2.convertMaps(src[..., 0], src[..., 1], cv2.CV_16SC2)

    def _hand_eye_view(self) -> list:
        ls = self.bc.getLinkState(self.arm_id, self.flange_link, computeForwardKinematics=True)
        pos, quat = ls[4], ls[5]
        R = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
        eye = np.array(pos) + R @ np.array(HAND_EYE_POS)
        look = np.array(pos) + R @ np.array(HAND_EYE_LOOK)
        up = R @ np.array((1.0, 0.0, 0.0))
        return p.computeViewMatrix(eye.tolist(), look.tolist(), up.tolist())

    def render(self, lighting: Lighting) -> dict[str, np.ndarray]:
        """RGB uint8 (H, W, 3) image of every configured camera."""
        h, w = self.size
        out = {}
        light = dict(
            lightDirection=lighting.direction,
            lightColor=lighting.color,
            lightAmbientCoeff=lighting.ambient,
            lightDiffuseCoeff=lighting.diffuse,
            lightSpecularCoeff=lighting.specular,
            shadow=0,
            renderer=p.ER_TINY_RENDERER,
            flags=p.ER_NO_SEGMENTATION_MASK,
            physicsClientId=self.bc._client,
        )
        for name in self.names:
            if name == "hand_eye":
                view = self._hand_eye_view()
                ww, wh = self._wh
                rgba = p.getCameraImage(ww, wh, view, self._wide_proj, **light)[2]
                wide = cv2.cvtColor(
                    np.asarray(rgba, np.uint8).reshape(wh, ww, 4), cv2.COLOR_RGBA2RGB
                )
                img = cv2.remap(
                    wide,
                    self._map1,
                    self._map2,
                    cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_CONSTANT,
                    borderValue=0,
                )
            else:
                view, proj, _ = self._fixed[name]
                rgba = p.getCameraImage(w, h, view, proj, **light)[2]
                img = cv2.cvtColor(np.asarray(rgba, np.uint8).reshape(h, w, 4), cv2.COLOR_RGBA2RGB)
            self._views[name] = view
            out[name] = img
        return out

    def pinhole(self, name: str) -> tuple[list, list, int, int]:
        """View and projection matrices, width and height of the pinhole render of `name` now.

        The hand-eye camera's is the wide render before the fisheye remap (same view matrix).
        """
        if name == "hand_eye":
            return self._hand_eye_view(), self._wide_proj, *self._wh
        view, proj, _ = self._fixed[name]
        h, w = self.size
        return view, proj, w, h

    def project(self, name: str, points: np.ndarray) -> np.ndarray:
        """(N, 2) pixel coordinates (u, v) of world points (N, 3) in the last frame of `name`.

        Points behind the camera get NaN.
        """
        h, w = self.size
        view = self._views.get(name) or (
            self._hand_eye_view() if name == "hand_eye" else self._fixed[name][0]
        )
        V = np.array(view).reshape(4, 4).T  # OpenGL column-major -> row-major
        pts = np.c_[np.asarray(points, float), np.ones(len(points))] @ V.T  # (N, 4) camera frame
        x, y, z = pts[:, 0], pts[:, 1], -pts[:, 2]  # the camera looks along -z
        with np.errstate(invalid="ignore", divide="ignore"):
            if name == "hand_eye":
                r = np.hypot(x, y)
                theta = np.arctan2(r, z)
                k = FISHEYE_D
                td = theta * (
                    1 + k[0] * theta**2 + k[1] * theta**4 + k[2] * theta**6 + k[3] * theta**8
                )
                scale = np.where(r > 1e-12, td / np.maximum(r, 1e-12), 0.0) * self.fisheye_f
                uv = np.stack([w / 2 + x * scale, h / 2 - y * scale], axis=-1)
            else:
                f = self._fixed[name][2]
                uv = np.stack([w / 2 + f * x / z, h / 2 - f * y / z], axis=-1)
        uv[z <= 0] = np.nan
        return uv
