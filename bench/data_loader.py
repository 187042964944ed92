"""Training-loader throughput and peak memory at a profile (default: params.yaml's).

    .venv/bin/python bench/data_loader.py --out results/bench/data_loader.json

Uses the profile's pair cache (paths.pairs) when it exists; otherwise builds a synthetic one of
the profile's sizes in a temporary folder through the real pipeline (write_episode -> ingest ->
build_pairs): 3 cameras at the sim resolution, about 5,000 frames. Then it iterates the
PairsDataModule's train loader exactly as training does (batch train.batch_size, workers
data.loader_workers, prev_cameras = the correlation camera) in the disk mode and in the
in-memory mode, and writes samples/s and peak memory per mode as JSON.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import psutil

from corract.compose import params_from_cli
from corract.data.atomic import write_json
from corract.data.dataset import PairsDataModule
from corract.data.ingest import ingest
from corract.data.pairs import build_pairs
from corract.data.synthetic import write_synthetic_episodes


def _sample_rss(stop: threading.Event, peaks: dict[str, int]) -> None:
    """Sample the RSS of this process and the summed RSS of its loader workers (copy-on-write
    pages count once per process there, so the workers' figure overstates what they add).
    Sampled rather than ru_maxrss: a process started by one that was bigger inherits its peak."""
    me = psutil.Process()
    while not stop.is_set():
        with contextlib.suppress(psutil.Error):  # a worker may exit between listing and reading
            peaks["main"] = max(peaks["main"], me.memory_info().rss)
            kids = sum(c.memory_info().rss for c in me.children(recursive=True))
            peaks["workers"] = max(peaks["workers"], kids)
        stop.wait(0.02)


def synthetic_cache(root: Path, params, frames: int, seed: int) -> Path:
    """A cache of about `frames` frames in episodes of 150-300 steps (like recorded ones)."""
    rng = np.random.default_rng(seed)
    lengths: list[int] = []
    while sum(lengths) < frames:
        lengths.append(int(rng.integers(150, 301)))
    lengths[-1] -= sum(lengths) - frames
    lengths = [n for n in lengths if n > 0]
    sim = params.sim
    write_synthetic_episodes(
        root / "episodes", lengths, seed=seed, cameras=sim.cameras,
        height=sim.image_height, width=sim.image_width,
    )  # fmt: skip
    store = ingest([root / "episodes"], root / "episodes.zarr", progress=False)
    return build_pairs(store, root / "pairs.zarr", params.data, progress=False)


def measure(pairs: Path, params, mode: str, batches: int, epochs_cap: int) -> dict:
    d = params.data
    stop, peaks = threading.Event(), {"main": 0, "workers": 0}
    sampler = threading.Thread(target=_sample_rss, args=(stop, peaks), daemon=True)
    sampler.start()
    t0 = time.perf_counter()
    dm = PairsDataModule(
        pairs, params.train.batch_size, d.val_fraction, params.seed, d.loader_workers,
        prev_cameras=(d.correlation_camera,), in_memory=mode, in_memory_max_gb=d.in_memory_max_gb,
    )  # fmt: skip
    dm.setup("fit")
    setup_s = time.perf_counter() - t0
    loader = dm.train_dataloader()
    samples, first_batch_s, t_start = 0, None, time.perf_counter()
    t_steady = None
    done = 0
    for _ in range(epochs_cap):
        for batch in loader:
            n = int(batch["qpos"].shape[0])
            if first_batch_s is None:
                first_batch_s = time.perf_counter() - t_start  # includes worker start-up
                t_steady = time.perf_counter()
            else:
                samples += n
            done += 1
            if done >= batches:
                break
        if done >= batches:
            break
    steady_s = time.perf_counter() - t_steady
    stop.set()
    sampler.join()
    del loader  # shuts persistent workers down
    return {
        "in_memory": dm.cache.in_memory,
        "setup_seconds": round(setup_s, 3),
        "first_batch_seconds": round(first_batch_s, 3),
        "batches": done,
        "samples_per_s": round(samples / steady_s, 1),
        "peak_rss_main_mb": round(peaks["main"] / 2**20, 1),
        "peak_rss_workers_mb": round(peaks["workers"] / 2**20, 1),
    }


def _measure_in_child(args: argparse.Namespace, pairs: Path, mode: str) -> dict:
    """Run one mode in a fresh process, so its peak memory is its own."""
    with tempfile.NamedTemporaryFile(suffix=".json") as f:
        cmd = [sys.executable, __file__, "--out", f.name]
        cmd += ["--profile", args.profile] if args.profile else []
        cmd += ["--params", str(args.params)] if args.params else []
        cmd += ["--pairs", str(pairs), "--batches", str(args.batches), "--measure", mode]
        subprocess.run(cmd, check=True)
        return json.loads(Path(f.name).read_text())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="JSON file to write")
    ap.add_argument("--profile", default=None, help="compose ./conf with this profile")
    ap.add_argument("--params", type=Path, default=None, help="params file (./params.yaml)")
    ap.add_argument("--pairs", type=Path, default=None, help="cache to read (default: paths.pairs)")
    ap.add_argument("--workdir", type=Path, default=None, help="keep a synthetic cache here")
    ap.add_argument("--frames", type=int, default=5000, help="size of a synthetic cache")
    ap.add_argument("--batches", type=int, default=200, help="batches timed per mode")
    ap.add_argument("--measure", choices=["never", "always"], help=argparse.SUPPRESS)
    ap.add_argument(
        "--train-samples-per-s", type=float, default=60.0,
        help="what training the correlation policy consumes (the upper estimate at cpu)",
    )  # fmt: skip
    args = ap.parse_args()
    params = params_from_cli(args.params, args.profile)
    if args.measure:  # child process: one mode
        args.out.write_text(
            json.dumps(measure(args.pairs, params, args.measure, args.batches, 100))
        )
        return
    pairs = args.pairs or Path(params.paths.pairs)
    with tempfile.TemporaryDirectory(prefix="bench-data-") as tmp:
        source = "existing"
        if not pairs.exists() or args.workdir is not None:
            work = args.workdir or Path(tmp)
            pairs = work / "pairs.zarr"
            if not pairs.exists():
                t0 = time.perf_counter()
                pairs = synthetic_cache(work, params, args.frames, params.seed)
                source = f"synthetic (built in {time.perf_counter() - t0:.1f} s)"
            else:
                source = "synthetic (reused)"
        dm = PairsDataModule(pairs, 1, 0.0, 0, 0, in_memory="never")
        dm.setup()
        results = {
            "profile": params.profile,
            "cache": str(pairs) if source == "existing" else "synthetic",
            "cache_source": source,
            "frames": dm.cache.n_frames,
            "frames_nbytes_mb": round(dm.cache.frames_nbytes(pairs) / 2**20, 1),
            "features": dm.features,
            "batch_size": params.train.batch_size,
            "loader_workers": params.data.loader_workers,
            "prev_cameras": [params.data.correlation_camera],
            "cpu_count": os.cpu_count(),
            "modes": {
                "disk": _measure_in_child(args, pairs, "never"),
                "in_memory": _measure_in_child(args, pairs, "always"),
            },
        }
    need = 3 * args.train_samples_per_s
    results["training_samples_per_s_estimate"] = args.train_samples_per_s
    results["target_samples_per_s"] = need
    for name, r in results["modes"].items():
        r["meets_target"] = r["samples_per_s"] >= need
        print(
            f"{name}: {r['samples_per_s']} samples/s (target {need}), "
            f"peak {r['peak_rss_main_mb']} MB"
        )
    write_json(args.out, results)


if __name__ == "__main__":
    main()
