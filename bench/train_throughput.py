"""Training throughput (samples/s) per policy at a profile, for comparison with loader throughput.

    .venv/bin/python bench/train_throughput.py --profile cpu \
        --out results/bench/train_throughput.json

Each registered policy is trained by the same PolicyModule and Trainer settings as
`corract train run` (AdamW, clipping, the profile's batch size) for `--warmup` optimizer steps,
then timed over `--steps` more. Time runs from the start of the first timed batch to the end of
the last one, so data loading is included; `data_wait_fraction` is the part of it spent between
batches (the loader's share). Validation is off. The frame-pair cache is `paths.pairs` if it exists
at the profile's resolution, otherwise a synthetic one (random frames, the real data pipeline:
write_episode -> ingest -> build_pairs) in a temporary folder.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from corract.compose import params_from_cli
from corract.config import Params, cpu_has_bf16
from corract.data.atomic import write_json
from corract.train import (
    PolicyModule,
    build_policy,
    count_parameters,
    make_datamodule,
    make_trainer,
)
from sim.config import CAMERA_NAMES, JOINT_NAMES


def synthetic_cache(root: Path, params: Params, episodes: int, frames: int) -> Path:
    """A pair cache of random frames at the profile's sim and training resolutions."""
    from corract.data.episode import episode_name, write_episode
    from corract.data.ingest import ingest
    from corract.data.pairs import build_pairs

    rng = np.random.default_rng(params.seed)
    h, w, dim = params.sim.image_height, params.sim.image_width, len(JOINT_NAMES)
    for e in range(episodes):
        qpos = np.cumsum(rng.normal(0, 0.01, (frames, dim)), axis=0).astype(np.float32)  # (T, D)
        write_episode(
            root / "episodes" / episode_name(e),
            qpos=qpos,
            action=np.roll(qpos, -1, axis=0),
            images={c: rng.integers(0, 256, (frames, h, w, 3), np.uint8) for c in CAMERA_NAMES},
            fps=float(params.sim.control_hz),
            seed=e,
            joint_names=JOINT_NAMES,
        )
    store = ingest([root / "episodes"], root / "episodes.zarr", progress=False)
    return build_pairs(store, root / "pairs.zarr", params.data, progress=False)


class StepTimer(L.Callback):
    """Times optimizer steps `warmup` .. `warmup + steps - 1` and the gaps between them."""

    def __init__(self, warmup: int) -> None:
        self.warmup = warmup
        self.t_start = self.t_end = self._t_batch_end = 0.0
        self.samples = 0
        self.wait = 0.0

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        now = time.perf_counter()
        if trainer.global_step == self.warmup:
            self.t_start = now
        elif trainer.global_step > self.warmup:
            self.wait += now - self._t_batch_end  # fetching this batch

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        self._t_batch_end = time.perf_counter()
        if trainer.global_step > self.warmup:  # global_step counts the step just taken
            self.samples += int(batch["qpos"].shape[0])
            self.t_end = self._t_batch_end


def bench_policy(params: Params, name: str, pairs: Path, warmup: int, steps: int) -> dict:
    L.seed_everything(params.seed, verbose=False)
    probe = make_datamodule(params, pairs)
    policy = build_policy(params, name, probe.features, probe.stats)
    prev = tuple(getattr(policy, "prev_cameras", ()))
    dm = make_datamodule(params, pairs, prev) if prev else probe
    cfg = dataclasses.replace(
        params.train,
        epochs=10_000,  # max_steps ends the run; the tiny synthetic cache may need many epochs
        max_steps=warmup + steps,
        limit_val_batches=0.0,
        sanity_val_steps=0,
    )
    timer = StepTimer(warmup)
    recipe = cfg.recipe_for(name)  # the policy's own optimiser, schedule and clipping
    trainer = make_trainer(cfg, None, [timer], progress=False, grad_clip=recipe.grad_clip)
    trainer.fit(PolicyModule(policy, cfg, recipe), datamodule=dm)
    seconds = timer.t_end - timer.t_start
    return {
        "samples_per_s": timer.samples / seconds,
        "step_ms": 1000 * seconds / steps,
        "data_wait_fraction": timer.wait / seconds,
        "timed_steps": steps,
        "batch_size": cfg.batch_size,
        "params": count_parameters(policy),
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default=None, help="compose ./conf with this profile")
    ap.add_argument("--params", type=Path, default=None, help="params file (./params.yaml)")
    ap.add_argument("--out", type=Path, required=True, help="JSON file to write")
    ap.add_argument("--policies", nargs="*", default=None, help="default: every registered one")
    ap.add_argument("--pairs", type=Path, default=None, help="cache (default: paths.pairs)")
    ap.add_argument("--warmup", type=int, default=3, help="untimed optimizer steps")
    ap.add_argument("--steps", type=int, default=10, help="timed optimizer steps")
    ap.add_argument("--episodes", type=int, default=4, help="synthetic cache: episodes")
    ap.add_argument("--frames", type=int, default=40, help="synthetic cache: frames per episode")
    ap.add_argument("--precision", default=None, help="override train.precision (bf16-mixed)")
    ap.add_argument("--loader-workers", type=int, default=None, help="override data.loader_workers")
    args = ap.parse_args(argv)
    if args.steps < 1 or args.warmup < 1:
        ap.error("--steps and --warmup must be at least 1")

    from corract.data.pairs import open_pairs
    from corract.policies.registry import registered_policies

    params = params_from_cli(args.params, args.profile)
    if args.precision is not None:
        params = dataclasses.replace(
            params, train=dataclasses.replace(params.train, precision=args.precision)
        )
    if args.loader_workers is not None:
        params = dataclasses.replace(
            params, data=dataclasses.replace(params.data, loader_workers=args.loader_workers)
        )
    names = args.policies or registered_policies()
    unknown = sorted(set(names) - set(registered_policies()))
    if unknown:
        ap.error(f"--policies: unknown {unknown}; registered: {registered_policies()}")
    pairs = args.pairs or Path(params.paths.pairs)
    source = str(pairs)
    load_start = os.getloadavg()[0]  # other work on the machine slows every number below
    with tempfile.TemporaryDirectory(prefix="corract-bench-") as tmp:
        attrs = dict(open_pairs(pairs).attrs) if pairs.exists() else {}
        size = (attrs.get("image_height"), attrs.get("image_width"))
        if size != (params.data.image_height, params.data.image_width):
            print(f"no {params.profile}-profile cache at {pairs}: building a synthetic one")
            pairs = synthetic_cache(Path(tmp), params, args.episodes, args.frames)
            source = f"synthetic ({args.episodes} episodes x {args.frames} frames, random)"
        results = {}
        for name in names:
            results[name] = bench_policy(params, name, pairs, args.warmup, args.steps)
            print(f"{name}: {results[name]['samples_per_s']:.1f} samples/s", flush=True)
    report = {
        "profile": params.profile,
        "cache": source,
        "device": str(params.train.accelerator),
        "precision": params.train.resolved_precision(),
        "cpu_bf16": cpu_has_bf16(),
        "loader_workers": params.data.loader_workers,
        "torch_threads": torch.get_num_threads(),
        "cpu_count": os.cpu_count(),
        "machine": platform.machine(),
        "load_avg_1m": [round(load_start, 2), round(os.getloadavg()[0], 2)],  # start, end
        "warmup_steps": args.warmup,
        "policies": results,
    }
    write_json(args.out, report)
    return report


if __name__ == "__main__":
    main()
