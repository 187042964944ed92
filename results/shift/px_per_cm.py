"""How many image pixels one centimetre of target motion makes in each fixed camera.

    python results/shift/px_per_cm.py [--params P] [--at X Y Z] [--shift PX]

Projects a point at `--at` (default: the target's start region, (0.35, 0, 0.10) m) and the same
point moved 1 cm along world x, y and z through each global camera's view and projection
matrices (`sim.cameras.GLOBAL_CAMERAS`) at the params' image size, and prints the displacement
in pixels. With `--shift PX` it also prints the target motion that a random image shift of
+-PX pixels (`policy.<name>.shift_pixels`) is equivalent to: the absolute position a fixed
camera encodes is what such a shift blurs. No simulation runs: only the cameras' matrices.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pybullet as p

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "results" / "brake-phase"))

from motion_px import pixel_of  # noqa: E402

from corract.config import load_params  # noqa: E402


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--params", type=Path, default=None, help="params file (./params.yaml)")
    ap.add_argument("--at", type=float, nargs=3, default=(0.35, 0.0, 0.10), metavar=("X", "Y", "Z"))
    ap.add_argument("--shift", type=float, default=3.0, help="a random shift of +-PX pixels")
    args = ap.parse_args(argv)

    from sim.cameras import FAR, GLOBAL_CAMERAS, NEAR

    cfg = load_params(args.params).sim
    h, w = cfg.image_height, cfg.image_width
    at = np.asarray(args.at, dtype=float)
    moved = at + 0.01 * np.eye(3)  # (3, 3): 1 cm along x, y, z
    print(f"target at {at.tolist()} m, images {h}x{w}")
    print(f"| camera | axis | px per cm | cm per px | +-cm equal to a +-{args.shift:g} px shift |")
    print("|---|---|---|---|---|")
    for name, (eye, look, fov) in GLOBAL_CAMERAS.items():
        view = p.computeViewMatrix(eye, look, (0, 0, 1))
        proj = p.computeProjectionMatrixFOV(fov, w / h, NEAR, FAR)
        uv = pixel_of(np.vstack([at, moved]), view, proj, h, w)  # (4, 2)
        for axis, d in zip("xyz", np.linalg.norm(uv[1:] - uv[0], axis=1), strict=True):
            if d < 1e-6:  # motion along the optical axis: no image motion at first order
                print(f"| {name} | {axis} | {d:.2f} | - | - |")
                continue
            print(f"| {name} | {axis} | {d:.2f} | {1 / d:.2f} | {args.shift / d:.1f} |")


if __name__ == "__main__":
    main()
