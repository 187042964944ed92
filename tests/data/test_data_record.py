"""Recording with the real simulator and expert: determinism across worker counts, dropping."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import corract.data.record as rec
from corract.compose import compose_params
from corract.config import DataConfig, NoiseConfig
from corract.data import read_episode
from corract.data.ingest import ingest, open_store


@pytest.fixture(scope="module")
def smoke_sim():
    return compose_params("smoke").sim  # 48x64 images


def test_record_is_deterministic_across_worker_counts(tmp_path: Path, smoke_sim, all_files) -> None:
    kw = dict(episodes=2, seed=7, scenario="standard", config=smoke_sim, keep_failed=True)
    one = rec.record(tmp_path / "w1", workers=1, episode_seconds=1.5, progress=False, **kw)
    two = rec.record(tmp_path / "w2", workers=2, episode_seconds=1.5, progress=False, **kw)
    assert one["episodes"] == two["episodes"]
    files = sorted(p.name for p in (tmp_path / "w1").iterdir())
    assert files == ["episode_000000.hdf5", "episode_000001.hdf5", rec.SUMMARY_NAME]
    for name in files[:2]:
        a, b = read_episode(tmp_path / "w1" / name), read_episode(tmp_path / "w2" / name)
        for key in ("qpos", "qvel", "effort", "action"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
        for cam, frames in a.images.items():
            assert frames.shape == (15, 48, 64, 3)
            np.testing.assert_array_equal(frames, b.images[cam])
        assert a.info.seed == 7 + int(name[8:14]) and a.info.scenario["name"] == "standard"
        assert a.info.fps == smoke_sim.control_hz and a.info.success is not None
    assert all_files(tmp_path / "w1") == all_files(tmp_path / "w2")  # byte-identical
    # the episodes differ from each other (seed + i), and ingest accepts the folder
    e0, e1 = (read_episode(tmp_path / "w1" / n) for n in files[:2])
    assert not np.array_equal(e0.images["global_front"], e1.images["global_front"])
    store = open_store(ingest([tmp_path / "w1"], tmp_path / "s.zarr", progress=False))
    assert store.attrs["n_frames"] == 30 and store.attrs["scenarios"][0]["name"] == "standard"


def test_failed_episodes_are_dropped_and_counted(tmp_path: Path, smoke_sim, monkeypatch) -> None:
    """Odd seeds 'fail' (the real episode, its success flag forced): files keep their attempt
    number, so dropped episodes leave gaps; the summary lists them."""
    real = rec.run_expert_episode

    def alternate(scenario, seed, config, noise=None, expert=None):
        ep = real(scenario, seed, config, noise, expert)
        ep["success"] = seed % 2 == 0
        return ep

    monkeypatch.setattr(rec, "run_expert_episode", alternate)
    summary = rec.record(
        tmp_path / "eps",
        3,
        seed=0,
        scenario="standard",
        config=smoke_sim,
        workers=1,
        episode_seconds=0.5,
        progress=False,
    )
    names = sorted(p.name for p in (tmp_path / "eps").glob("*.hdf5"))
    assert names == ["episode_000000.hdf5", "episode_000002.hdf5"]
    assert (summary["kept"], summary["dropped"]) == (2, [1])
    on_disk = json.loads((tmp_path / "eps" / rec.SUMMARY_NAME).read_text())
    assert on_disk["dropped"] == [1] and "seconds" not in on_disk


def test_the_experts_fin_rule_and_brake_are_recorded(tmp_path: Path, smoke_sim) -> None:
    kw = dict(seed=0, scenario="standard", config=smoke_sim, workers=1, progress=False)
    kw["keep_failed"] = True  # half a second: the expert has not grasped yet
    expert = rec.expert_settings(DataConfig(expert_feature="nearest", expert_brake_seconds=1.5))
    summary = rec.record(tmp_path / "eps", 1, episode_seconds=0.5, expert=expert, **kw)
    on_disk = json.loads((tmp_path / "eps" / rec.SUMMARY_NAME).read_text())
    assert summary["expert_feature"] == on_disk["expert_feature"] == "nearest"
    assert summary["expert_brake_seconds"] == on_disk["expert_brake_seconds"] == 1.5
    with pytest.raises(ValueError, match="expert_brake_seconds: expected seconds > 0"):
        DataConfig(expert_brake_seconds=0.0)


def test_all_failed_writes_nothing(tmp_path: Path, smoke_sim, monkeypatch) -> None:
    real = rec.run_expert_episode
    monkeypatch.setattr(rec, "run_expert_episode", lambda *a: {**real(*a), "success": False})
    with pytest.raises(RuntimeError, match="all 1 expert episodes"):
        rec.record(
            tmp_path / "eps",
            1,
            0,
            "standard",
            replace(smoke_sim),
            workers=1,
            episode_seconds=0.5,
            progress=False,
        )
    assert list(tmp_path.iterdir()) == []


def test_noise_moves_the_arm_but_the_labels_stay_the_experts(smoke_sim) -> None:
    """DART: the executed targets are perturbed, the stored actions are the clean plan (the
    expert re-plans from the target's state, which the arm does not touch in 3 s)."""
    cfg = replace(smoke_sim, episode_seconds=3.0)
    clean = rec.run_expert_episode("standard", 3, cfg)
    noise = NoiseConfig(std=0.03, tau=0.5)
    noisy = rec.run_expert_episode("standard", 3, cfg, noise)
    again = rec.run_expert_episode("standard", 3, cfg, noise)
    np.testing.assert_allclose(noisy["action"], clean["action"], atol=1e-6)
    assert np.abs(noisy["qpos"][:, :6] - clean["qpos"][:, :6]).max() > 0.01
    np.testing.assert_array_equal(noisy["qpos"], again["qpos"])  # deterministic
    np.testing.assert_array_equal(noisy["perturbation"], again["perturbation"])  # seeded
    assert noisy["perturbation"].shape == (len(noisy["action"]), 6)
    assert clean["perturbation"].shape == (len(clean["action"]), 0)
    assert np.abs(noisy["perturbation"][0]).max() < 0.03  # it starts at 0 and grows smoothly


def test_joint_noise_is_smooth_scaled_and_decays_after_the_grasp() -> None:
    noise = rec.JointNoise(NoiseConfig(std=0.01, tau=2.0), dims=6, dt=0.1, seed=0)
    x = np.array([noise.step(grow=True) for _ in range(60000)])
    assert np.std(x[2000:]) == pytest.approx(0.01, rel=0.1)
    # smooth: second differences at 10 Hz stay far below the MASD limit J1 0.178 rad/s^2
    masd = np.abs(np.diff(x, 2, axis=0)).mean() / 0.1**2
    assert masd < 0.178 / 4
    before = noise.value.copy()
    after = np.array([noise.step(grow=False) for _ in range(120)])
    assert np.abs(after[-1]).max() < 0.05 * np.abs(before).max()  # gone within 6 tau
    with pytest.raises(ValueError, match="record_noise: expected std >= 0 and tau > 0"):
        NoiseConfig(std=0.01, tau=0.0)
    with pytest.raises(ValueError, match=r"record_noise\.release_tau: expected null or > 0"):
        NoiseConfig(std=0.01, release_tau=0.0)


def test_joint_noise_released_faster_at_the_grasp() -> None:
    """release_tau 0.5 s: gone within 3 s of the grasp, where tau 2 s leaves most of it."""
    tails = {}
    for release in (None, 0.5):
        noise = rec.JointNoise(NoiseConfig(0.01, 2.0, release), dims=6, dt=0.1, seed=1)
        for _ in range(600):
            noise.step(grow=True)
        before = np.abs(noise.value).max()
        after = np.array([noise.step(grow=False) for _ in range(30)])  # 3 s
        assert np.abs(np.diff(after, axis=0)).max() < 0.2 * before  # a smooth decay, no jump
        tails[release] = np.abs(after[-1]).max() / before
    assert tails[0.5] < 0.05 < 0.25 < tails[None]


def test_noise_is_released_when_the_expert_starts_closing(smoke_sim) -> None:
    """Released at the grasp, a perturbed arm would grasp off-pose and strain against the
    expert's targets; released when the gripper starts closing, it is back before contact."""
    noise = NoiseConfig(std=0.01, tau=2.0, release_tau=0.3)
    ep = rec.run_expert_episode("standard", 0, replace(smoke_sim, episode_seconds=30.0), noise)
    grip = ep["action"][:, 6]
    close = int(np.argmax(grip < grip[0] - 1e-4))  # the first step the expert closes
    assert close > 0 and ep["success"]
    size = np.abs(ep["perturbation"]).max(axis=1)  # (T,)
    assert size[close] > 1e-3  # it was perturbing the approach
    assert size[close + 15] < 0.05 * size[close]  # gone 1.5 s later, before the fingers touch


def test_a_longer_recorded_hold_adds_frames_of_the_expert_holding_still(smoke_sim) -> None:
    # data.record_hold_seconds: the episode goes on at rest; the success criterion's 1 s hold is
    # what the evaluation keeps (sim.rest_hold_seconds), only the recording is longer
    full = replace(smoke_sim, episode_seconds=30.0)  # the smoke profile ends before the grasp
    base = rec.run_expert_episode("standard", 0, full)
    held = rec.run_expert_episode("standard", 0, replace(full, rest_hold_seconds=2.5))
    assert base["success"] and held["success"]
    extra = round(1.5 * smoke_sim.control_hz)
    n = len(base["action"])
    assert len(held["action"]) == n + extra
    np.testing.assert_array_equal(held["qpos"][:n], base["qpos"])  # the same episode until then
    tail = held["qpos"][n - 1 :, :6]
    assert np.abs(tail - tail[0]).max() < 2e-3  # rad: the arm holds still over the added frames
    assert np.abs(held["action"][n:, :6] - held["qpos"][n:, :6]).max() < 2e-3


def test_the_recorded_hold_is_passed_to_the_env_and_summarised(
    tmp_path: Path, smoke_sim, monkeypatch
) -> None:
    seen = []
    real = rec.run_expert_episode
    monkeypatch.setattr(
        rec, "run_expert_episode", lambda s, i, c, *a: seen.append(c) or real(s, i, c, *a)
    )
    kw = dict(seed=0, scenario="standard", config=smoke_sim, workers=1, progress=False)
    summary = rec.record(
        tmp_path / "eps", 1, episode_seconds=0.5, keep_failed=True, hold_seconds=4.0, **kw
    )
    assert seen[0].rest_hold_seconds == 4.0 and summary["rest_hold_seconds"] == 4.0
    with pytest.raises(ValueError, match="record_hold_seconds: expected seconds > 0 or null"):
        DataConfig(record_hold_seconds=0.0)
