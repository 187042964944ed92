"""`target_occlusion`: 3-D occluders in the scene, placed and timed from the episode seed.

Everything is drawn at reset from the episode's image generator, so the same seed gives the same
occlusions (`camera_occlusion`, the lens's blackouts in image space, is sim/scenarios/lens.py;
measuring what a camera sees of the target is sim/scenarios/visibility.py).

- target_occlusion puts occluders in the scene: one flat panel per camera (a thin box of mass 0
  without a collision shape: the cameras see it, the arm and the target pass through it), which
  every camera renders from its own viewpoint. A panel slides in its camera's *screen*, a plane
  across that camera's view axis at `depth_share` of the way to the nearest point of the region
  the target can cross (`crossing_region`, from the scene's geometry alone: centres from the
  start box to the workspace's end, x 0.15..0.55 m, |y| <= 0.23 m with the heading cone, plus the
  workpiece's size). The hand-eye camera's screen lies in its view at the start pose `HOME_Q`, at
  `hand_eye_depth_share` (nearer, so that its panel stays out of the global views). Per episode
  and panel the image generator draws a direction, a period (`min_period`..`max_period` s), a
  phase, a shade and a goal g, uniform in the middle half of `hidden_fraction`; the panel swings
  back and forth along the direction at constant speed, +-A about the middle of the region's
  silhouette. Nothing depends on the target's start or pose: the panels' image positions share
  the region with the target's, nothing more (tests/sim/test_occlusion.py: |r| < 0.2).

How the hidden fraction is held: a frame hides the target from a camera when at most
`visible_limit` (a quarter) of its pixels stays visible (`inspect_target` measures it on
segmentation masks). A panel of width W, at least the target's, sweeping at constant speed hides a
target anywhere in the region while its middle is within (W - c) / 2 of the target's, where c is
the core span of the target's silhouette along the sweep (between the quantiles visible_limit and
1 - visible_limit of its area): (W - c) / (2 A) of the time, if A >= (E + W) / 2 (the panel clears
the region, of extent E, on both sides). So panels are sized once per world for the highest goal
in every direction, W >= (g E + c) / (1 - g): about 0.3 x 0.45 m half a metre before the fixed
cameras, 0.21 x 0.27 m 7 cm before the hand-eye's start view; each episode sets A = (W - c) / (2 g).
Each pass hides the target completely for a while (W exceeds it). What the model leaves out (the
target's yaw and its distance from the region's middle, where an episode cuts a period, other
cameras' panels) moves a measured fraction at most 0.04 from its goal. Measured by
bench/occlusion.py over 20 episodes at 96x128, per camera: 0.23-0.36 of the frames hidden with
the arm held (hand-eye 0.26-0.35), 0.22-0.37 with the scripted expert acting (it succeeds in all
20), 0.14-0.28 fully hidden; |r| <= 0.05 between the occluders' and the target's image centres
(0.97-1.0 for the old panel that followed the target). The panels add about 4 ms (a quarter) to
an `env.step` at 96x128.

The hand-eye camera is held to that range only while the arm keeps its start pose: the camera
moves with the arm, its panel does not, and an approaching arm soon looks past it. Over the
scripted expert's episodes the target is hidden from it for `HAND_EYE_APPROACH_HIDDEN` of the
frames (measured: 0.03-0.08, mean 0.05), within the first 2-3 s. Holding 20-40 % during an
approach would take a region-sized panel just above the target, which would hide it from the
global views at the same times.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import pybullet as p

from sim.cameras import (
    FAR,
    FISHEYE_PINHOLE_HALF_FOV_DEG,
    GLOBAL_CAMERAS,
    HAND_EYE_LOOK,
    HAND_EYE_POS,
)
from sim.config import SimConfig
from sim.geometry import BODY_SIZE, FIN_SIZE, FIN_Y, MOUNT_Z
from sim.piper import flange_pose
from sim.platform import HOME_Q
from sim.scenarios.base import EpisodeStart, Scenario, register

# ---------------------------------------------------------------- target_occlusion


@dataclass(frozen=True)
class TargetOcclusionParams:
    # Share of an episode's frames with the target hidden, per camera (the hand-eye camera's only
    # while the arm keeps its start pose); goals are drawn from the middle half.
    hidden_fraction: tuple[float, float] = (0.2, 0.4)
    visible_limit: float = 0.25  # a frame hides the target when at most this share stays visible
    min_period: float = 3.0  # s, one sweep there and back
    max_period: float = 7.0
    depth_share: float = 0.8  # fixed cameras: screen depth / the region's nearest depth
    hand_eye_depth_share: float = 0.5  # the same in the hand-eye camera's start view

    def __post_init__(self) -> None:
        lo, hi = self.hidden_fraction
        if not 0.0 < lo <= hi < 1.0:
            raise ValueError(f"hidden_fraction must satisfy 0 < low <= high < 1, got {lo}, {hi}")
        if not 0.0 <= self.visible_limit < 0.5:
            raise ValueError(f"visible_limit must be in [0, 0.5), got {self.visible_limit}")
        if not 0.0 < self.min_period <= self.max_period:
            raise ValueError("periods must satisfy 0 < min_period <= max_period")
        for name in ("depth_share", "hand_eye_depth_share"):
            if not 0.0 < getattr(self, name) < 1.0:
                raise ValueError(f"{name} must be in (0, 1), got {getattr(self, name)}")


# Measured, not held: share of frames hiding the target from the hand-eye camera while the
# scripted expert approaches (bench/occlusion.py; see the module docstring).
HAND_EYE_APPROACH_HIDDEN = (0.01, 0.15)
PARK_POSITION = (0.0, 0.0, -2.0 * FAR)  # beyond every camera's far plane: out of every view
PANEL_THICKNESS = 0.004  # m
PANEL_RGB = (0.36, 0.46, 0.64)  # slate blue, times a seeded shade: unlike the orange workpiece
PANEL_SHADE = (0.6, 1.3)
NEAR_DEPTH = 0.05  # m: region points closer to a camera than this do not shape its screen
DIRECTIONS = 90  # sweep directions (half a turn, 2 deg apart) over which a panel is sized
REGION_SAMPLES = (13, 13, 3)  # grid over the crossing region's box (x, y, z) for its silhouette
SILHOUETTE_RASTER = 64  # cells across the nominal target's silhouette, for its area along a sweep


def crossing_region(config: SimConfig) -> tuple[tuple[float, float], tuple[float, float]]:
    """x and y ranges (m, world) the workpiece centre can cross, from the scene's fixed geometry.

    From the start box toward the arm until the workspace ends (`workspace_x[0]`), drifting
    sideways by at most the heading cone over that run; never this episode's start or path.
    """
    run = config.target_start_x[1] - config.workspace_x[0]
    drift = run * np.tan(np.deg2rad(config.heading_cone_deg))
    y0 = max(config.workspace_y[0], config.target_start_y[0] - drift)
    y1 = min(config.workspace_y[1], config.target_start_y[1] + drift)
    return (config.workspace_x[0], config.target_start_x[1]), (y0, y1)


def _target_box(
    x: tuple[float, float], y: tuple[float, float], n: tuple[int, int, int]
) -> np.ndarray:
    """(N, 3) grid points of the box the workpiece and fins fill with centres in x times y."""
    hx, hy = BODY_SIZE[0] / 2, BODY_SIZE[1] / 2
    z = (MOUNT_Z - BODY_SIZE[2] / 2, MOUNT_Z + BODY_SIZE[2] / 2 + FIN_SIZE[2])
    axes = [
        np.linspace(lo, hi, k)
        for (lo, hi), k in zip(((x[0] - hx, x[1] + hx), (y[0] - hy, y[1] + hy), z), n, strict=True)
    ]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)  # (N, 3)


@dataclass(frozen=True)
class Screen:
    """The plane one camera's occluder slides in: perpendicular to its view axis at `depth`.

    In-plane coordinates (m) run along the camera's right and up axes from the axis point; a world
    point maps onto the plane along its ray to the eye, so the plane's coordinates are the image's
    up to the scale f / depth (constant speed in the plane is constant speed in the image).
    """

    camera: str
    eye: np.ndarray  # (3,)
    right: np.ndarray  # (3,) unit
    up: np.ndarray  # (3,) unit
    forward: np.ndarray  # (3,) unit, the view axis
    depth: float  # m
    half_field: tuple[float, float]  # tangents of the half field of view (horizontal, vertical)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) plane coordinates of world points (N, 3), and which lie in front and in view."""
        rel = np.asarray(points, float) - self.eye  # (N, 3)
        z = rel @ self.forward
        with np.errstate(divide="ignore", invalid="ignore"):
            tan = np.stack([rel @ self.right, rel @ self.up], axis=-1) / z[:, None]  # (N, 2)
        seen = (z > NEAR_DEPTH) & (np.abs(tan) <= self.half_field).all(axis=1)
        return tan * self.depth, seen

    def point(self, ab: np.ndarray) -> np.ndarray:
        """World point (3,) of plane coordinates (2,)."""
        return self.eye + self.depth * self.forward + ab[0] * self.right + ab[1] * self.up


def camera_screens(config: SimConfig, params: TargetOcclusionParams) -> list[Screen]:
    """One screen per configured camera, part of the way from it to the crossing region.

    Fixed cameras: their poses, the screen at `depth_share` of the region's nearest depth.
    Hand-eye: its pose with the arm at `HOME_Q` (every episode's start pose here), the screen at
    `hand_eye_depth_share`; the camera moves with the arm, its screen does not.
    """
    aspect = config.image_width / config.image_height
    views = {}
    for name, (eye, look, fov) in GLOBAL_CAMERAS.items():
        tv = np.tan(np.deg2rad(fov / 2))
        views[name] = (np.array(eye), np.array(look), np.array((0.0, 0.0, 1.0)), (tv * aspect, tv))
    flange = flange_pose(HOME_Q)  # the URDF's link6 frame is the DH flange frame
    rot, pos = flange[:3, :3], flange[:3, 3]
    th = np.tan(np.deg2rad(FISHEYE_PINHOLE_HALF_FOV_DEG))
    views["hand_eye"] = (
        pos + rot @ np.array(HAND_EYE_POS),
        pos + rot @ np.array(HAND_EYE_LOOK),
        rot @ np.array((1.0, 0.0, 0.0)),  # image up is the flange's x axis (sim.cameras)
        (th, th / aspect),
    )
    region = _target_box(*crossing_region(config), REGION_SAMPLES)
    out = []
    for name in config.cameras:
        eye, look, up, half = views[name]
        fwd = (look - eye) / np.linalg.norm(look - eye)
        right = np.cross(fwd, up)
        right /= np.linalg.norm(right)
        screen = Screen(name, eye, right, np.cross(right, fwd), fwd, 1.0, half)
        _, seen = screen.project(region)
        nearest = float(((region[seen] - eye) @ fwd).min())
        share = params.hand_eye_depth_share if name == "hand_eye" else params.depth_share
        out.append(dataclasses.replace(screen, depth=share * nearest))
    return out


def _extent(points: np.ndarray, direction: np.ndarray) -> tuple[float, float]:
    """Length and midpoint of 2-D points (N, 2) along a unit direction (2,)."""
    s = points @ direction
    return float(s.max() - s.min()), float(s.max() + s.min()) / 2


def _core(area: np.ndarray, direction: np.ndarray, k: float) -> float:
    """Span along `direction` between the k and 1 - k quantiles of a silhouette's area (N, 2)."""
    lo, hi = np.quantile(area @ direction, (k, 1.0 - k))
    return float(hi - lo)


def _target_silhouette(screen: Screen, xy: tuple[float, float]) -> np.ndarray:
    """(N, 2) points filling the workpiece's silhouette on a screen, centre at `xy`, yaw 0.

    The union of the body's and the two fins' projected boxes (each convex), rasterised.
    """
    hx, hy, hz = (s / 2 for s in BODY_SIZE)
    x, y = xy
    top = MOUNT_Z + hz
    boxes = [((x - hx, x + hx), (y - hy, y + hy), (MOUNT_Z - hz, top))]
    for side in (1.0, -1.0):
        fy = y + side * FIN_Y
        boxes.append(
            (
                (x - FIN_SIZE[0] / 2, x + FIN_SIZE[0] / 2),
                (fy - FIN_SIZE[1] / 2, fy + FIN_SIZE[1] / 2),
                (top, top + FIN_SIZE[2]),
            )
        )
    polygons = [screen.project(np.array(list(itertools.product(*b))))[0] for b in boxes]
    corners = np.concatenate(polygons)  # (24, 2)
    lo = corners.min(axis=0)
    scale = (SILHOUETTE_RASTER - 1) / (corners.max(axis=0) - lo).max()
    raster = np.zeros((SILHOUETTE_RASTER, SILHOUETTE_RASTER), np.uint8)
    for poly in polygons:
        hull = cv2.convexHull(np.round((poly - lo) * scale).astype(np.int32))
        cv2.fillConvexPoly(raster, hull, 1)
    rows, cols = np.nonzero(raster)
    return lo + np.stack([cols, rows], axis=-1) / scale  # (N, 2)


@dataclass(frozen=True)
class Panel:
    """One camera's occluder: a flat box on its screen, sized once per world from the geometry."""

    screen: Screen
    region: np.ndarray  # (N, 2) the crossing region's silhouette on the screen, within the view
    target: np.ndarray  # (M, 2) points filling the workpiece's silhouette at the region's centre
    width: float  # m, across the sweep
    length: float  # m, along the panel's long side (perpendicular to the sweep)


def plan_panels(config: SimConfig, params: TargetOcclusionParams) -> list[Panel]:
    """Screens and panel sizes: wide enough for the highest goal in every sweep direction.

    A panel of width W (at least the target's) hides the target while it leaves at most k
    (`visible_limit`) of the target's silhouette area uncovered: while its middle is within
    (W - c) / 2 of the middle of the target's core, c the core's span along the sweep (between
    the k and 1 - k quantiles of the area). Swinging +-A at constant speed, that is (W - c) / (2 A)
    of the time wherever the target is, as long as A >= (E + W) / 2 (the panel clears the
    region, of extent E, on both sides). So goal g needs W >= (g E + c) / (1 - g).
    """
    x, y = crossing_region(config)
    centre = ((x[0] + x[1]) / 2, (y[0] + y[1]) / 2)
    g, k = _goal_range(params)[1], params.visible_limit
    angles = np.linspace(0.0, np.pi, DIRECTIONS, endpoint=False)
    dirs = np.stack([np.cos(angles), np.sin(angles)], axis=-1)  # (D, 2)
    panels = []
    for screen in camera_screens(config, params):
        ab, seen = screen.project(_target_box(x, y, REGION_SAMPLES))
        region = ab[seen]
        target = _target_silhouette(screen, centre)
        along = region @ dirs.T  # (N, D): the region along each sweep direction
        extent = along.max(axis=0) - along.min(axis=0)  # (D,); across a direction: its normal's
        spread = target @ dirs.T  # (M, D)
        lo, hi = np.quantile(spread, (k, 1.0 - k), axis=0)  # (D,) each
        width = max(
            float(((g * extent + hi - lo) / (1 - g)).max()),
            float((spread.max(axis=0) - spread.min(axis=0)).max()),  # it can hide all of it
        )
        panels.append(Panel(screen, region, target, width, float(extent.max())))
    return panels


def _goal_range(params: TargetOcclusionParams) -> tuple[float, float]:
    """Each episode's goal per camera: uniform in the middle half of `hidden_fraction`."""
    lo, hi = params.hidden_fraction
    return lo + (hi - lo) / 4, hi - (hi - lo) / 4


@dataclass(frozen=True)
class Sweep:
    """One episode's motion of one panel: back and forth at constant speed along `direction`."""

    direction: np.ndarray  # (2,) unit, on the screen
    centre: np.ndarray  # (2,) the region's middle along and across the direction
    amplitude: float  # m: the panel's centre swings +-amplitude about `centre`
    period: float  # s, there and back
    phase: float  # share of a period at t = 0
    goal: float  # the hidden fraction this sweep is sized for
    shade: float

    def offset(self, t: float) -> float:
        """Signed distance (m) of the panel's centre from `centre` at time t: a triangle wave."""
        u = (t / self.period + self.phase) % 1.0
        return self.amplitude * (4.0 * abs(u - 0.5) - 1.0)


def draw_sweep(panel: Panel, params: TargetOcclusionParams, rng: np.random.Generator) -> Sweep:
    """A panel's sweep for one episode, from the image generator and the geometry alone."""
    angle = rng.uniform(0.0, np.pi)
    n = np.array((np.cos(angle), np.sin(angle)))
    m = np.array((-n[1], n[0]))
    goal = rng.uniform(*_goal_range(params))
    (e, mid_n), mid_m = _extent(panel.region, n), _extent(panel.region, m)[1]
    hide = panel.width - _core(panel.target, n, params.visible_limit)  # hiding stretch per pass
    amplitude = max(hide / (2 * goal), (e + panel.width) / 2)
    return Sweep(
        direction=n,
        centre=mid_n * n + mid_m * m,
        amplitude=amplitude,
        period=rng.uniform(params.min_period, params.max_period),
        phase=rng.uniform(0.0, 1.0),
        goal=goal,
        shade=rng.uniform(*PANEL_SHADE),
    )


def _quaternion(rot: np.ndarray) -> tuple[float, float, float, float]:
    """xyzw quaternion of a rotation matrix (3, 3) (Shepperd's method)."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rot
    tr = r00 + r11 + r22
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = ((r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s, s / 4)
    elif r00 > r11 and r00 > r22:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        q = (s / 4, (r01 + r10) / s, (r02 + r20) / s, (r21 - r12) / s)
    elif r11 > r22:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
        q = ((r01 + r10) / s, s / 4, (r12 + r21) / s, (r02 - r20) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
        q = ((r02 + r20) / s, (r12 + r21) / s, s / 4, (r10 - r01) / s)
    return tuple(float(v) for v in q)


def panel_pose(panel: Panel, sweep: Sweep, t: float) -> tuple[tuple, tuple]:
    """World position and xyzw orientation of a panel at time t (box x across the sweep)."""
    sc = panel.screen
    ab = sweep.centre + sweep.offset(t) * sweep.direction
    n, m = sweep.direction, np.array((-sweep.direction[1], sweep.direction[0]))
    across = n[0] * sc.right + n[1] * sc.up
    along = m[0] * sc.right + m[1] * sc.up
    # (3, 3) columns: the box's axes; its thin z faces the camera (right x up = -forward)
    rot = np.stack([across, along, np.cross(across, along)], axis=1)
    return tuple(float(v) for v in sc.point(ab)), _quaternion(rot)


@register("target_occlusion")
class TargetOcclusion(Scenario):
    """Visual-only panels sweeping between each camera and the region the target crosses."""

    Params = TargetOcclusionParams

    occluder_ids: tuple[int, ...] = ()

    def build_scene(self, bc: Any, config: SimConfig) -> None:
        self.panels = plan_panels(config, self.params)
        ids = []
        for panel in self.panels:
            half = (panel.width / 2, panel.length / 2, PANEL_THICKNESS / 2)
            vis = bc.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=(*PANEL_RGB, 1.0))
            # mass 0 and no collision shape: seen by the cameras, never touched by arm or target
            ids.append(bc.createMultiBody(0.0, -1, vis, basePosition=PARK_POSITION))
        self.occluder_ids = tuple(ids)
        self.sweeps: list[Sweep] = []
        self._poses: list[tuple[tuple, tuple]] = []

    def start(self, config: SimConfig, rng: np.random.Generator, cell: int | None) -> EpisodeStart:
        if not hasattr(self, "panels"):  # reset without a world (build_scene): plan anyway
            self.panels = plan_panels(config, self.params)
        self.sweeps = [draw_sweep(panel, self.params, self.image_rng) for panel in self.panels]
        self._shaded = False
        return super().start(config, rng, cell)

    def before_render(self, platform: Any, t: float) -> None:
        if not self.sweeps or not self.occluder_ids:
            return
        bc = platform.bc
        self._poses = [
            panel_pose(pn, sw, t) for pn, sw in zip(self.panels, self.sweeps, strict=True)
        ]
        for body, (pos, quat) in zip(self.occluder_ids, self._poses, strict=True):
            bc.resetBasePositionAndOrientation(body, pos, quat)
        if not self._shaded:  # colours are no part of the saved state: set once per episode
            for body, sw in zip(self.occluder_ids, self.sweeps, strict=True):
                rgba = (*(float(sw.shade * c) for c in PANEL_RGB), 1.0)
                bc.changeVisualShape(body, -1, rgbaColor=rgba)
            self._shaded = True

    def park(self, bc: Any) -> None:
        """Move every occluder out of every view (analysis only; `unpark` puts them back)."""
        for body in self.occluder_ids:
            bc.resetBasePositionAndOrientation(body, PARK_POSITION, (0.0, 0.0, 0.0, 1.0))

    def unpark(self, bc: Any) -> None:
        """Put the occluders back where the last `before_render` placed them (if any did)."""
        if not self._poses:  # nothing rendered yet: they stay parked, as built
            return
        for body, (pos, quat) in zip(self.occluder_ids, self._poses, strict=True):
            bc.resetBasePositionAndOrientation(body, pos, quat)
