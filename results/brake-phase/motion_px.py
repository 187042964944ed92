"""How far the target moves in the correlation camera's image between the two frames corract sees.

    python results/brake-phase/motion_px.py [--params P] [--episodes N] [--seed S] [--gaps 1 3 5]
        [--project-size H W] [--cell PX]

Runs N seeded `standard` expert episodes (the params' bench and expert settings) and projects
the target's centre (`info["target_pose"]`, privileged, read only here) through the correlation
camera's own view and projection matrices (`sim.cameras.GLOBAL_CAMERAS`) at the params' image
size, or at `--project-size` (the same episodes), at every control step. For each frame gap it
prints the image displacement between frame t and frame t - gap, in pixels and in cells of the
backbone's feature map: the grid the 4D cost volume is built on, 2^(layers + 1) pixels a cell
for ResNet-18 cut after `policy.corract.backbone_layers` (or `--cell`). Free: before the grasp;
held: after it, to the episode's end. The fins move with the centre, plus the target's yaw.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pybullet as p

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from corract.config import load_params
from corract.data.record import expert_settings


def pixel_of(points: np.ndarray, view: list, proj: list, h: int, w: int) -> np.ndarray:
    """(T, 3) world points -> (T, 2) pixel coordinates (u right, v down) through GL matrices."""
    V = np.array(view).reshape(4, 4).T  # pybullet returns column-major 4x4
    P = np.array(proj).reshape(4, 4).T
    hom = np.c_[points, np.ones(len(points))] @ (P @ V).T  # (T, 4) clip coordinates
    ndc = hom[:, :2] / hom[:, 3:4]  # (T, 2) in [-1, 1]
    return np.c_[(ndc[:, 0] + 1) * w / 2, (1 - ndc[:, 1]) * h / 2]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--params", type=Path, default=None, help="params file (./params.yaml)")
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gaps", type=int, nargs="+", default=[1, 3, 5])
    ap.add_argument(
        "--project-size",
        type=int,
        nargs=2,
        metavar=("H", "W"),
        default=None,
        help="project at this image size instead of the params' (the same episodes)",
    )
    ap.add_argument(
        "--cell",
        type=int,
        default=None,
        help="pixels a feature cell (default: 2^(policy.corract.backbone_layers + 1))",
    )
    args = ap.parse_args(argv)

    import sim
    from sim.cameras import FAR, GLOBAL_CAMERAS, NEAR
    from sim.expert import ScriptedExpert

    params = load_params(args.params)
    cfg, cam = params.sim, params.data.correlation_camera
    h, w = args.project_size or (cfg.image_height, cfg.image_width)
    eye, look, fov = GLOBAL_CAMERAS[cam]
    view = p.computeViewMatrix(eye, look, (0, 0, 1))
    proj = p.computeProjectionMatrixFOV(fov, w / h, NEAR, FAR)
    layers = params.policy_config("corract").backbone_layers
    cell = args.cell or 2 ** (layers + 1)  # pixels per feature cell
    free: dict[int, list[float]] = {g: [] for g in args.gaps}
    held: dict[int, list[float]] = {g: [] for g in args.gaps}
    for k in range(args.episodes):
        seed = args.seed + k
        env = sim.make_env("standard", seed=seed, config=cfg)
        obs, info = env.reset(seed=seed)
        expert = ScriptedExpert.from_env(env, seed, expert_settings(params.data))
        expert.reset(obs, info, seed=seed)
        centres, grasped = [], []
        done = False
        while not done:
            centres.append(np.asarray(info["target_pose"][:3], dtype=float))
            grasped.append(bool(info["grasped"]))
            obs, _, term, trunc, info = env.step(expert.act(obs, info))
            done = term or trunc
        env.close()
        uv = pixel_of(np.array(centres), view, proj, h, w)  # (T, 2)
        g_mask = np.array(grasped)
        for gap in args.gaps:
            d = np.linalg.norm(uv[gap:] - uv[:-gap], axis=1)  # (T - gap,)
            both = g_mask[gap:] & g_mask[:-gap]
            free[gap] += d[~g_mask[gap:]].tolist()
            held[gap] += d[both].tolist()
    print(
        f"camera {cam}, projected at {h}x{w}, {cfg.control_hz} Hz, feature cell {cell} px "
        f"(backbone_layers {layers}, unless --cell); "
        f"{args.episodes} expert episodes of standard from seed {args.seed}"
    )
    print(
        "| gap (steps) | phase | steps | median px | 90th pct px | median cells | 90th pct cells |"
    )
    print("|---|---|---|---|---|---|---|")
    for gap in args.gaps:
        for name, vals in (("free", free[gap]), ("held", held[gap])):
            if not vals:
                continue
            v = np.array(vals)
            med, p90 = np.median(v), np.percentile(v, 90)
            print(
                f"| {gap} | {name} | {len(v)} | {med:.3f} | {p90:.3f} | {med / cell:.4f} | "
                f"{p90 / cell:.4f} |"
            )


if __name__ == "__main__":
    main()
