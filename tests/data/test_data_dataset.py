"""Samples equal the source episodes; the split is by episode and seeded; memory == disk."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from corract.config import DataConfig
from corract.data import read_episode
from corract.data.dataset import PairsDataModule, PairsDataset, split_episodes
from corract.data.ingest import ingest
from corract.data.pairs import build_pairs
from sim.config import CAMERA_NAMES

K, GAP = 4, 2


@pytest.fixture
def pairs(episodes: list[Path], tmp_path: Path) -> Path:
    store = ingest([episodes[0].parent], tmp_path / "s.zarr", progress=False)
    cfg = DataConfig(image_height=32, image_width=40, chunk_size=K, pair_gap=GAP)  # no resize
    return build_pairs(store, tmp_path / "p.zarr", cfg, progress=False)


@pytest.mark.parametrize("in_memory", [False, True])
def test_samples_equal_source_episodes(pairs: Path, episodes: list[Path], in_memory: bool) -> None:
    ds = PairsDataset(pairs, prev_cameras=("global_front",), in_memory=in_memory)
    sources = [read_episode(p) for p in episodes]
    assert len(ds) == sum(len(ep.qpos) for ep in sources)
    for i in range(len(ds)):
        item = ds[i]
        ep = sources[int(item["episode_index"])]
        t = int(item["frame_index"])
        T = len(ep.qpos)
        p = max(t - GAP, 0)
        np.testing.assert_array_equal(item["qpos"].numpy(), ep.qpos[t])
        np.testing.assert_array_equal(item["prev_qpos"].numpy(), ep.qpos[p])
        np.testing.assert_array_equal(item["effort"].numpy(), ep.effort[t])
        for cam in CAMERA_NAMES:
            img = item["images"][cam]
            assert img.dtype == torch.uint8 and img.shape == (3, 32, 40)
            np.testing.assert_array_equal(img.permute(1, 2, 0).numpy(), ep.images[cam][t])
        assert list(item["prev_images"]) == ["global_front"]
        prev = item["prev_images"]["global_front"].permute(1, 2, 0).numpy()
        np.testing.assert_array_equal(prev, ep.images["global_front"][p])
        steps = np.minimum(np.arange(t, t + K), T - 1)
        assert item["action"].dtype == torch.float32 and item["action"].shape == (K, 7)
        np.testing.assert_array_equal(item["action"].numpy(), ep.action[steps])
        assert item["action_is_pad"].tolist() == (np.arange(t, t + K) > T - 1).tolist()


def test_item_dtypes_and_empty_prev(pairs: Path) -> None:
    item = PairsDataset(pairs, indices=[3])[0]
    assert item["prev_images"] == {}
    assert item["episode_index"].dtype == torch.int64 and item["action_is_pad"].dtype == torch.bool
    with pytest.raises(ValueError, match="prev_cameras"):
        PairsDataset(pairs, prev_cameras=("nope",))
    with pytest.raises(IndexError):
        PairsDataset(pairs, indices=[10_000])


def test_end_padding_hold_trains_on_the_repeated_last_action(
    pairs: Path, lengths: tuple[int, ...]
) -> None:
    """ "hold": the steps past an episode's end stay the repeated last action and are not padding
    (so the loss counts them); "mask" (the default) marks them. The datamodule passes it on."""
    last = lengths[0] - 1  # the last frame of episode 0: every later chunk step is past its end
    masked = PairsDataset(pairs, indices=[last])[0]
    held = PairsDataset(pairs, indices=[last], end_padding="hold")[0]
    assert masked["action_is_pad"].tolist() == [False] + [True] * (K - 1)
    assert held["action_is_pad"].tolist() == [False] * K
    torch.testing.assert_close(held["action"], masked["action"])
    assert (held["action"] == held["action"][0]).all()  # the last action, repeated
    dm = PairsDataModule(pairs, 4, 0.0, seed=0, num_workers=0, end_padding="hold")
    batch = next(iter(dm.train_dataloader()))
    assert not batch["action_is_pad"].any()
    with pytest.raises(ValueError, match="end_padding"):
        PairsDataset(pairs, end_padding="zero")


def test_split_is_by_episode_and_seeded() -> None:
    a_train, a_val = split_episodes(20, 0.2, seed=1)
    _, b_val = split_episodes(20, 0.2, seed=1)
    _, c_val = split_episodes(20, 0.2, seed=2)
    assert a_val.tolist() == b_val.tolist() and a_val.tolist() != c_val.tolist()
    assert len(a_val) == 4 and sorted([*a_train, *a_val]) == list(range(20))
    assert len(split_episodes(2, 0.01, 0)[1]) == 1  # at least one val episode
    assert len(split_episodes(1, 0.5, 0)[1]) == 0 and len(split_episodes(5, 0.0, 0)[1]) == 0


def test_datamodule(pairs: Path, lengths: tuple[int, ...]) -> None:
    dm = PairsDataModule(pairs, 5, 0.25, seed=0, num_workers=0, prev_cameras=("global_front",))
    assert dm.features == {
        "cameras": list(CAMERA_NAMES),
        "image_height": 32,
        "image_width": 40,
        "state_dim": 7,
        "action_dim": 7,
        "chunk_size": K,
        "correlation_camera": "global_front",
        "fps": 10.0,
    }
    assert {"action_mean", "action_std", "qpos_min", "action_max"} <= set(dm.stats)
    dm.setup("fit")
    assert dm.cache.in_memory  # tiny cache: 'auto' loads it
    train_eps = set(dm.train_set.cache.low["episode_index"][dm.train_set.indices].tolist())
    val_eps = set(dm.val_set.cache.low["episode_index"][dm.val_set.indices].tolist())
    assert len(val_eps) == 1 and not train_eps & val_eps and len(train_eps | val_eps) == 4
    assert len(dm.train_set) + len(dm.val_set) == sum(lengths)
    batches = list(dm.train_dataloader())
    assert batches[0]["images"]["hand_eye"].shape == (5, 3, 32, 40)
    assert batches[0]["prev_images"]["global_front"].shape == (5, 3, 32, 40)
    seen = torch.cat([b["episode_index"] for b in batches]).unique().tolist()
    assert set(seen) == train_eps
    again = list(PairsDataModule(pairs, 5, 0.25, 0, 0).train_dataloader())
    assert torch.equal(again[0]["frame_index"], batches[0]["frame_index"])  # seeded shuffle
    assert len(list(dm.val_dataloader())) >= 1
    never = PairsDataModule(pairs, 5, 0.25, 0, 0, in_memory="never")
    never.setup()
    assert not never.cache.in_memory
    assert PairsDataModule(pairs, 5, 0.25, 0, 0, in_memory_max_gb=1e-9).use_memory() is False


def test_loader_workers(pairs: Path) -> None:
    dm = PairsDataModule(pairs, 8, 0.25, seed=0, num_workers=1, in_memory="never")
    loader = dm.train_dataloader()
    assert loader.persistent_workers
    n = sum(len(b["qpos"]) for b in loader)
    assert n == len(dm.train_set)


def test_shuffle_seed_changes_the_order_not_the_split(pairs: Path) -> None:
    """train.seed (shuffle_seed) retrains on the same split in another batch order."""

    def split_and_order(shuffle_seed: int | None) -> tuple[set, set, torch.Tensor]:
        dm = PairsDataModule(pairs, 5, 0.25, 0, 0, shuffle_seed=shuffle_seed)
        dm.setup("fit")
        low = dm.train_set.cache.low["episode_index"]
        train_eps = set(low[dm.train_set.indices].tolist())
        val_eps = set(dm.val_set.cache.low["episode_index"][dm.val_set.indices].tolist())
        order = torch.cat([b["frame_index"] for b in dm.train_dataloader()])
        return train_eps, val_eps, order

    base, same, other = split_and_order(None), split_and_order(0), split_and_order(1)
    assert base[:2] == same[:2] == other[:2]  # the split follows the data seed only
    assert torch.equal(base[2], same[2])  # null shuffle seed: the data seed
    assert not torch.equal(base[2], other[2])
    assert sorted(base[2].tolist()) == sorted(other[2].tolist())  # same samples, reordered


def test_the_grip_clock_is_served_from_each_episodes_finger_force(
    pairs: Path, episodes: list[Path]
) -> None:
    from corract.data.grip import GripClock

    sources = [read_episode(p) for p in episodes]
    force = np.concatenate([ep.effort[:, -1] for ep in sources])
    onset = 0.5 * float(np.abs(force).max())  # some episodes cross it part way
    assert onset > 0
    ds = PairsDataset(pairs, grip_onset=onset)
    assert "grip_seconds" not in PairsDataset(pairs)[0]  # only when a policy asks for it
    fps = float(ds.cache.attrs["fps"])
    started = 0
    for e, ep in enumerate(sources):
        clock = GripClock(onset, fps)
        want = [clock.update(x) for x in ep.effort[:, -1]]
        items = [ds[i] for i in range(len(ds)) if int(ds[i]["episode_index"]) == e]
        got = [
            float(it["grip_seconds"]) for it in sorted(items, key=lambda x: int(x["frame_index"]))
        ]
        np.testing.assert_allclose(got, want, atol=1e-6)
        started += any(w > 0 for w in want)
    assert started  # the clock ran somewhere, so the comparison can fail


def test_the_hold_label_is_served_per_chunk_step_from_each_episode(
    pairs: Path, episodes: list[Path]
) -> None:
    from corract.data.grip import at_rest

    sources = [read_episode(p) for p in episodes]
    dims = (0, 1, 2)
    # a tolerance between the smallest and largest suffix range, so both labels occur
    tol = float(np.median([np.ptp(ep.action[-3:, list(dims)], axis=0).max() for ep in sources]))
    ds = PairsDataset(pairs, hold_label=(dims, tol))
    assert "hold" not in PairsDataset(pairs)[0]  # only when a policy asks for it
    seen = set()
    for i in range(len(ds)):
        item = ds[i]
        ep = sources[int(item["episode_index"])]
        t, T = int(item["frame_index"]), len(ep.action)
        rest = at_rest(ep.action, np.array([T]), dims, tol)
        want = rest[np.minimum(np.arange(t, t + K), T - 1)]  # past the end: the last frame's
        np.testing.assert_array_equal(item["hold"].numpy(), want.astype(np.float32))
        seen.update(want.tolist())
    assert seen == {False, True}  # both labels occurred, so the comparison can fail
    with pytest.raises(ValueError, match=r"hold dims \[9\] must be action dims"):
        PairsDataset(pairs, hold_label=((9,), tol))
