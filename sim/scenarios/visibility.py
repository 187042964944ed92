"""What each camera sees of the target: segmentation masks with the occluders in place and away.

For analysis, tests and benchmarks only (the env's observations never use it): the hidden
fractions and the occluder / target correlations of `target_occlusion` are measured with it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pybullet as p


@dataclass(frozen=True)
class TargetView:
    """What one camera sees of the target in the current frame (segmentation masks)."""

    target_pixels: int  # with the occluders parked out of view
    visible_pixels: int  # with the occluders in place
    target_centre: np.ndarray | None  # (2,) mean (u, v) of the target's pixels, occluders parked
    occluder_centre: np.ndarray | None  # (2,) mean (u, v) of all occluder pixels

    @property
    def visible(self) -> float:
        """Share of the target's pixels still visible (NaN: the target is not in this view)."""
        return self.visible_pixels / self.target_pixels if self.target_pixels else float("nan")


def _segmentation(bc: Any, view: list, proj: list, width: int, height: int) -> np.ndarray:
    seg = bc.getCameraImage(
        width,
        height,
        view,
        proj,
        renderer=p.ER_TINY_RENDERER,
        shadow=0,
        flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
    )[4]
    return np.asarray(seg, np.int64).reshape(height, width)  # (H, W): body + (link + 1) << 24


def _is_body(seg: np.ndarray, body: int, links: np.ndarray) -> np.ndarray:
    """(H, W) mask of a segmentation image's pixels on `links` of `body`."""
    return (seg >= 0) & ((seg & 0xFFFFFF) == body) & np.isin((seg >> 24) - 1, links)


def _centre(mask: np.ndarray) -> np.ndarray | None:
    v, u = np.nonzero(mask)
    return np.array((u.mean(), v.mean())) if len(u) else None


def inspect_target(env: Any) -> dict[str, TargetView]:
    """Per camera, the target's pixels with and without the occluders, from segmentation masks.

    Renders each camera's current view twice (occluders in place, then parked out of view) and
    counts the pixels of the workpiece and its fins. The hand-eye camera is measured on its wide
    pinhole render (the view its fisheye image is remapped from). For analysis and tests only:
    the env's observations never use it, and it leaves the scene as it found it.
    """
    base = env.unwrapped
    pl, cams, scenario = base.platform, base.cameras, base.scenario
    occluders = np.array(getattr(scenario, "occluder_ids", ()), np.int64)
    links = np.array([pl.stage_links["workpiece"], *pl.feature_ids], np.int64)
    specs = {name: cams.pinhole(name) for name in cams.names}
    shown = {name: _segmentation(pl.bc, *spec) for name, spec in specs.items()}
    if len(occluders):
        scenario.park(pl.bc)
        clear = {name: _segmentation(pl.bc, *spec) for name, spec in specs.items()}
        scenario.unpark(pl.bc)
    else:
        clear = shown
    out = {}
    for name in specs:
        on, off = shown[name], clear[name]
        t_on, t_off = (_is_body(seg, pl.target_id, links) for seg in (on, off))
        occ = (on >= 0) & np.isin(on & 0xFFFFFF, occluders)
        out[name] = TargetView(int(t_off.sum()), int(t_on.sum()), _centre(t_off), _centre(occ))
    return out


def target_visibility(env: Any) -> dict[str, float]:
    """Per camera, the share of the target's pixels left visible (NaN: the target is not in view).

    The frame hides the target from a camera when this is at most `visible_limit`.
    """
    return {name: view.visible for name, view in inspect_target(env).items()}


def box_centre_in_view(env: Any, cam: str, pose: np.ndarray) -> np.ndarray | None:
    """(2,) centre (u, v) of the target's projected bounding box in `cam`, None if behind it.

    What the former image-space panel of `target_occlusion` covered: the reference that shows
    how strongly an occluder that follows the target correlates with it.
    """
    from sim.geometry import BODY_SIZE, FIN_SIZE

    x, y, z, yaw = pose
    hx, hy = BODY_SIZE[0] / 2, BODY_SIZE[1] / 2
    c, s = np.cos(yaw), np.sin(yaw)
    pts = np.array(
        [
            (x + c * dx - s * dy, y + s * dx + c * dy, zz)
            for dx in (-hx, hx)
            for dy in (-hy, hy)
            for zz in (z - BODY_SIZE[2] / 2, z + BODY_SIZE[2] / 2 + FIN_SIZE[2])
        ]
    )  # (8, 3) corners, the fins' tops included
    uv = env.unwrapped.cameras.project(cam, pts)
    uv = uv[np.isfinite(uv).all(axis=1)]
    return (uv.min(axis=0) + uv.max(axis=0)) / 2 if len(uv) else None
