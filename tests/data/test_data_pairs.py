"""The frame-pair cache: indices with padding at both episode ends, resizing, statistics."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from corract.config import DataConfig
from corract.data import load_stats
from corract.data.ingest import ingest, open_store
from corract.data.pairs import (
    DELTA_KEYS,
    EFFORT_KEYS,
    PAIRS_FORMAT,
    STEP_KEYS,
    build_pairs,
    open_pairs,
    pair_indices,
)


def test_pair_indices_pad_both_episode_ends() -> None:
    ends = np.array([4, 7])  # episodes [0..3], [4..6]
    idx = pair_indices(ends, gap=2, chunk_size=3)
    assert idx["prev_index"].tolist() == [0, 0, 0, 1, 4, 4, 4]  # edge-padded at each start
    assert idx["episode_index"].tolist() == [0, 0, 0, 0, 1, 1, 1]
    assert idx["frame_index"].tolist() == [0, 1, 2, 3, 0, 1, 2]
    assert idx["chunk_index"][2].tolist() == [2, 3, 3]  # clamped to the episode's last frame
    assert idx["chunk_is_pad"][2].tolist() == [False, False, True]
    assert idx["chunk_index"][3].tolist() == [3, 3, 3]
    assert idx["chunk_is_pad"][3].tolist() == [False, True, True]
    assert idx["chunk_index"][4].tolist() == [4, 5, 6]  # never crosses into the next episode
    assert not idx["chunk_is_pad"][4].any()
    assert idx["chunk_is_pad"][6].tolist() == [False, True, True]
    with pytest.raises(ValueError, match="strictly increasing"):
        pair_indices(np.array([3, 3]), 1, 2)


def test_cache_contents(episodes: list[Path], tmp_path: Path) -> None:
    store_path = ingest([episodes[0].parent], tmp_path / "s.zarr", progress=False)
    cfg = DataConfig(image_height=16, image_width=20, chunk_size=5, pair_gap=1, std_min=0.05)
    cache = open_pairs(build_pairs(store_path, tmp_path / "p.zarr", cfg, progress=False))
    store = open_store(store_path)
    n = store["meta/episode_ends"][-1]
    src = store["data/images/global_side"][:]
    got = cache["images/global_side"][:]
    assert got.shape == (n, 16, 20, 3) and got.dtype == np.uint8
    want = cv2.resize(src[5], (20, 16), interpolation=cv2.INTER_AREA)
    np.testing.assert_array_equal(got[5], want)
    assert cache["chunk_index"].shape == (n, 5) and cache["chunk_is_pad"].dtype == bool
    qpos, action = store["data/qpos"][:], store["data/action"][:]
    stats = load_stats(tmp_path / "p.zarr")
    assert sorted(stats) == [
        "action_max", "action_mean", "action_min", "action_std",
        "delta_max", "delta_mean", "delta_min", "delta_std", "effort_mean", "effort_std",
        "qpos_max", "qpos_mean", "qpos_min", "qpos_std", "qstep_mean", "qstep_std",
    ]  # fmt: skip
    effort = store["data/effort"][:]
    np.testing.assert_array_equal(cache["effort"][:], effort)
    np.testing.assert_allclose(stats["effort_mean"], effort.mean(0), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(stats["effort_std"], np.maximum(effort.std(0), 0.05), rtol=1e-5)
    np.testing.assert_allclose(stats["qpos_mean"], qpos.mean(0), rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(stats["action_min"], action.min(0))
    np.testing.assert_array_equal(stats["qpos_max"], qpos.max(0))
    np.testing.assert_allclose(stats["action_std"], np.maximum(action.std(0), 0.05), rtol=1e-5)
    assert stats["qpos_std"].min() >= 0.05 and stats["qpos_std"].dtype == np.float32
    attrs = dict(cache.attrs)
    assert attrs["format"] == PAIRS_FORMAT and attrs["source_store"] == str(store_path)
    assert (attrs["image_height"], attrs["image_width"], attrs["chunk_size"]) == (16, 20, 5)
    assert attrs["correlation_camera"] == "global_front" and attrs["pair_gap"] == 1
    assert attrs["source_image_shapes"]["hand_eye"] == [32, 40]
    assert attrs["scenarios"] == store.attrs["scenarios"] and attrs["fps"] == 10.0


def test_delta_stats_are_those_of_the_chunk_offsets(episodes: list[Path], tmp_path: Path) -> None:
    """stats/delta_*: a_{t+j} - qpos_t over every non-padded chunk entry, brute force."""
    store_path = ingest([episodes[0].parent], tmp_path / "s.zarr", progress=False)
    cfg = DataConfig(image_height=16, image_width=20, chunk_size=5, std_min=1e-6)
    cache = open_pairs(build_pairs(store_path, tmp_path / "p.zarr", cfg, progress=False))
    stats = load_stats(tmp_path / "p.zarr")
    qpos, action = cache["qpos"][:].astype(np.float64), cache["action"][:].astype(np.float64)
    chunk, pad = cache["chunk_index"][:], cache["chunk_is_pad"][:]
    offsets = np.array(
        [action[chunk[t, j]] - qpos[t] for t in range(len(qpos)) for j in range(5) if not pad[t, j]]
    )
    assert len(offsets) < 5 * len(qpos)  # padded entries (past an episode's end) are left out
    for key, fn in (("mean", np.mean), ("std", np.std), ("min", np.min), ("max", np.max)):
        np.testing.assert_allclose(stats[f"delta_{key}"], fn(offsets, axis=0), atol=1e-5)
    assert (stats["delta_std"] < stats["action_std"]).any()


def test_std_clip_on_constant_joint(episodes: list[Path], tmp_path: Path) -> None:
    from corract.data.pairs import compute_stats

    x = np.ones((10, 3), np.float32)
    stats = compute_stats(x, x, std_min=0.01)
    assert stats["qpos_std"].tolist() == pytest.approx([0.01] * 3)


def test_missing_correlation_camera_is_refused(tmp_path: Path) -> None:
    from corract.data.synthetic import write_synthetic_episodes

    write_synthetic_episodes(tmp_path / "e", [5], cameras=("hand_eye",), height=16, width=16)
    store = ingest([tmp_path / "e"], tmp_path / "s.zarr", progress=False)
    with pytest.raises(ValueError, match="correlation camera 'global_front'"):
        build_pairs(store, tmp_path / "p.zarr", DataConfig(), progress=False)
    assert not (tmp_path / "p.zarr").exists()


def test_load_stats_reads_a_cache_without_limits(episodes: list[Path], tmp_path: Path) -> None:
    """A cache built before min/max were stored still loads (mean/std only); one without mean or
    std is refused with the fix."""
    import shutil

    store_path = ingest([episodes[0].parent], tmp_path / "s.zarr", progress=False)
    cfg = DataConfig(image_height=16, image_width=20, chunk_size=5)
    pairs = build_pairs(store_path, tmp_path / "p.zarr", cfg, progress=False)
    for key in (
        "qpos_min",
        "qpos_max",
        "action_min",
        "action_max",
        *DELTA_KEYS,
        *STEP_KEYS,
        *EFFORT_KEYS,
    ):
        shutil.rmtree(pairs / "stats" / key)
    assert sorted(load_stats(pairs)) == ["action_mean", "action_std", "qpos_mean", "qpos_std"]
    shutil.rmtree(pairs / "stats" / "qpos_std")
    with pytest.raises(ValueError, match=r"stats: missing \['qpos_std'\].*corract data pairs"):
        load_stats(pairs)


def test_data_cameras_select_and_order_the_cache(episodes: list[Path], tmp_path: Path) -> None:
    """`data.cameras` picks cameras of the store in its own order; null keeps them all."""
    store = ingest([episodes[0].parent], tmp_path / "s.zarr", progress=False)
    cfg = DataConfig(image_height=16, image_width=20, chunk_size=5)
    cache = open_pairs(build_pairs(store, tmp_path / "all.zarr", cfg, progress=False))
    assert cache.attrs["cameras"] == ["global_front", "global_side", "hand_eye"]  # store order
    pick = DataConfig(
        image_height=16, image_width=20, chunk_size=5, cameras=("hand_eye", "global_front")
    )
    cache = open_pairs(build_pairs(store, tmp_path / "pick.zarr", pick, progress=False))
    assert cache.attrs["cameras"] == ["hand_eye", "global_front"]
    assert cache.attrs["store_cameras"] == ["global_front", "global_side", "hand_eye"]
    assert sorted(name for name, _ in cache["images"].arrays()) == ["global_front", "hand_eye"]


def test_unknown_camera_names_store_setting_and_choices(
    episodes: list[Path], tmp_path: Path
) -> None:
    store = ingest([episodes[0].parent], tmp_path / "s.zarr", progress=False)
    bad = DataConfig(cameras=("cam_high", "global_front"))
    with pytest.raises(ValueError) as err:
        build_pairs(store, tmp_path / "p.zarr", bad, progress=False)
    msg = str(err.value)
    assert str(store) in msg and "data.cameras" in msg and "['cam_high']" in msg
    assert "['global_front', 'global_side', 'hand_eye']" in msg
    corr = DataConfig(correlation_camera="cam_high")
    with pytest.raises(ValueError, match=r"correlation camera .cam_high. \(data.correlation_"):
        build_pairs(store, tmp_path / "p.zarr", corr, progress=False)
    assert not (tmp_path / "p.zarr").exists()
    with pytest.raises(ValueError, match="not among cameras"):
        DataConfig(cameras=("hand_eye",))  # the default correlation camera left out
