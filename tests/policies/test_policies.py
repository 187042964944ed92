"""Every registered policy: interface, shapes per profile, overfitting, checkpoints, caching."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from corract.compose import compose_params
from corract.policies import load_policy, make_policy, save_policy
from corract.policies.registry import registered_policies

POLICIES = registered_policies()


def _policy(name: str, profile: str, features, **overrides):
    p = compose_params(profile)
    cfg = p.policy_config(name)
    if overrides:
        cfg = dataclasses.replace(cfg, **overrides)
    return make_policy(name, cfg, features, None, p.inference)


@pytest.mark.parametrize("name", POLICIES)
@pytest.mark.parametrize("profile", ["smoke", "cpu"])
def test_interface_and_shapes(name: str, profile: str, features_for, make_batch) -> None:
    torch.manual_seed(0)
    f = features_for(profile)
    fast = {"scheduler": "ddim", "num_inference_steps": 2} if name == "dp" else {}
    policy = _policy(name, profile, f, **fast)
    assert policy.name == name and policy.features == f
    batch = make_batch(f, 2, prev_cameras=policy.prev_cameras)
    out = policy.compute_loss(batch)
    assert "loss" in out and out["loss"].dim() == 0 and out["loss"].requires_grad
    assert {"l1", "kl"} <= set(out) if name != "dp" else "mse" in out
    assert all(not v.requires_grad for k, v in out.items() if k != "loss")
    out["loss"].backward()
    policy.on_train_step_end()
    groups = policy.param_groups(1e-4, 1e-5, 1e-4)
    ids = [id(p) for g in groups for p in g["params"]]
    trainable = [p for p in policy.parameters() if p.requires_grad]
    assert sorted(ids) == sorted(id(p) for p in trainable)  # each trainable param exactly once
    lrs = {g["name"]: g["lr"] for g in groups}
    assert lrs == {"main": 1e-4, "backbone": 1e-5}
    policy.eval().reset()
    obs = {
        k: v
        for k, v in make_batch(f, 1, 1, policy.prev_cameras).items()
        if not k.startswith("action")
    }
    chunk = policy.predict_action_chunk(obs)
    horizon = policy.config.horizon if name == "dp" else f.chunk_size
    assert chunk.shape == (1, horizon, f.action_dim)
    assert policy.select_action(obs).shape == (1, f.action_dim)


def test_prev_cameras(smoke_features) -> None:
    f = smoke_features
    assert _policy("act", "smoke", f).prev_cameras == ()
    assert _policy("corract", "smoke", f).prev_cameras == (f.correlation_camera,)
    assert _policy("dp", "smoke", f).prev_cameras == f.cameras


def test_paper_profile_forward_shapes(features_for, make_batch) -> None:
    """One paper-size corract forward at batch 1: the paper's stated shapes, measured."""
    torch.manual_seed(0)
    f = features_for("paper")
    assert (f.image_height, f.image_width) == (480, 640)
    policy = _policy("corract", "paper", f).eval()
    seen = {}

    def hook(key: str, use_input: bool):
        def record(module, args, out) -> None:  # returns None: the output is left untouched
            seen.setdefault(key, tuple((args[0] if use_input else out).shape))

        return record

    policy.encoder.register_forward_hook(hook("enc", True))
    policy.backbone_for(f.correlation_camera).register_forward_hook(hook("feat", False))
    obs = make_batch(f, 1, prev_cameras=policy.prev_cameras)
    chunk = policy.predict_action_chunk(obs)
    assert chunk.shape == (1, f.chunk_size, 7)
    s = policy.correlation.last_shapes
    assert s["features"] == [512, 15, 20] and seen["feat"][1:] == (512, 15, 20)
    assert s["cost_volume"] == [15, 20, 15, 20]
    assert s["cnn_chain"] == [[15, 20], [7, 10], [3, 5], [2, 3]]
    assert s["cnn_tokens"] == [6, 512]
    assert s["latents"] == [15, 20, 2, 512]
    assert s["cost_tokens"] == [600, 512]
    assert seen["enc"] == (1, 1502, 512)  # 900 visual + proprio + z + 600 cost tokens


@pytest.mark.parametrize("name", POLICIES)
def test_overfits_a_tiny_fixed_batch(name: str, smoke_features, make_batch) -> None:
    torch.manual_seed(0)
    # smoke sizes with one camera at 32x48 (2x3 features) to keep 100 steps fast
    f = dataclasses.replace(
        smoke_features,
        cameras=(smoke_features.correlation_camera,),
        image_height=32,
        image_width=48,
    )
    policy = _policy(name, "smoke", f)
    batch = make_batch(f, 2, seed=5, prev_cameras=policy.prev_cameras)
    opt = torch.optim.AdamW(policy.param_groups(1e-3, 1e-3, 0.0))
    history = []
    for i in range(100):
        if name == "dp":
            torch.manual_seed(i % 4)  # a fixed batch: the same 4 (noise, t) draws, in turn
        out = policy.compute_loss(batch)
        opt.zero_grad()
        out["loss"].backward()
        opt.step()
        policy.on_train_step_end()
        history.append({k: float(v.detach()) for k, v in out.items()})
    # dp: the mean over one cycle of the 4 draws; ACT-style: the first step (its l1 drops fast)
    n0 = 4 if name == "dp" else 1
    for key in ("loss", "mse" if name == "dp" else "l1"):
        first = sum(h[key] for h in history[:n0]) / n0
        last = sum(h[key] for h in history[-4:]) / 4
        assert last < first / 10, (name, key, first, last)


@pytest.mark.parametrize("name", POLICIES)
def test_checkpoint_round_trip(name: str, tmp_path, smoke_features, make_batch) -> None:
    torch.manual_seed(0)
    f = smoke_features
    stats = {
        "qpos_mean": [0.1] * 7,
        "qpos_std": [2.0] * 7,
        "action_mean": [0.2] * 7,
        "action_std": [3.0] * 7,
        "qpos_min": [-1.0] * 7,
        "qpos_max": [2.0] * 7,
        "action_min": [-3.0] * 7,
        "action_max": [4.0] * 7,
    }
    p = compose_params("smoke")
    policy = make_policy(name, p.policy_config(name), f, stats, p.inference)
    batch = make_batch(f, 2, prev_cameras=policy.prev_cameras)
    policy.compute_loss(batch)["loss"].backward()  # BatchNorm statistics move in training mode
    policy.on_train_step_end()
    policy.eval()
    path = save_policy(policy, tmp_path / "sub" / f"{name}.ckpt", extra={"epoch": 3})
    assert not list(path.parent.glob(".*tmp*"))
    raw = torch.load(path, weights_only=True)
    assert (
        raw["policy"] == name
        and raw["extra"] == {"epoch": 3}
        and raw["stats"]["action_std"] == [3.0] * 7
    )
    loaded = load_policy(path)
    assert loaded.config == policy.config and loaded.features == f
    assert loaded.inference == policy.inference
    torch.manual_seed(7)
    a = policy.predict_action_chunk(batch)
    torch.manual_seed(7)
    b = loaded.predict_action_chunk(batch)
    torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_bad_policy_files_are_clear_errors(tmp_path, smoke_features) -> None:
    junk = tmp_path / "junk.ckpt"
    junk.write_bytes(b"\x00garbage")
    with pytest.raises(ValueError, match=r"junk\.ckpt"):
        load_policy(junk)
    other = tmp_path / "other.ckpt"
    torch.save({"weights": torch.zeros(1)}, other)
    with pytest.raises(ValueError, match=r"other\.ckpt: not a corract policy file"):
        load_policy(other)
    policy = _policy("act", "smoke", smoke_features)
    good = save_policy(policy, tmp_path / "good.ckpt")
    payload = torch.load(good, weights_only=True)
    payload["config"]["d_model"] = 48
    torch.save(payload, tmp_path / "mismatch.ckpt")
    with pytest.raises(ValueError, match=r"mismatch\.ckpt: state_dict does not fit"):
        load_policy(tmp_path / "mismatch.ckpt")
    payload["config"]["n_heads"] = "eight"
    torch.save(payload, tmp_path / "typo.ckpt")
    with pytest.raises(ValueError, match=r"typo\.ckpt.*config\.n_heads"):
        load_policy(tmp_path / "typo.ckpt")
    with pytest.raises(FileNotFoundError, match=r"absent\.ckpt"):
        load_policy(tmp_path / "absent.ckpt")


@pytest.mark.parametrize("shared", [False, True])
def test_corract_caches_previous_features(shared: bool, smoke_features, make_batch) -> None:
    torch.manual_seed(0)
    f = smoke_features
    policy = _policy("corract", "smoke", f, shared_backbone=shared).eval()
    cam = f.correlation_camera
    frames = [make_batch(f, 1, seed=s)["images"] for s in range(3)]
    qpos = torch.zeros(1, 7)
    obs = lambda t: {"qpos": qpos, "images": frames[t], "prev_images": {cam: frames[t - 1][cam]}}
    policy.predict_action_chunk(obs(1))
    cached = policy.predict_action_chunk(obs(2))  # prev frame of step 2 == current frame of step 1
    assert (policy.cache_hits, policy.cache_misses) == (1, 1)
    policy.reset()
    fresh = policy.predict_action_chunk(obs(2))
    assert policy.cache_misses == 2
    torch.testing.assert_close(cached, fresh, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("name", ["act", "corract"])
def test_shared_backbone_is_one_resnet_run_once(name: str, smoke_features, make_batch) -> None:
    """shared_backbone: one ResNet for all cameras, one batched pass, the same features."""
    torch.manual_seed(0)
    f = smoke_features
    own = _policy(name, "smoke", f)
    policy = _policy(name, "smoke", f, shared_backbone=True).eval()
    bb = policy.backbone_for(f.cameras[0])
    assert list(policy.backbones) == ["shared"]
    assert all(policy.backbone_for(c) is bb for c in f.cameras)
    n_bb = sum(p.numel() for p in bb.parameters())
    count = lambda m: sum(p.numel() for p in m.parameters())
    assert count(own) - count(policy) == (len(f.cameras) - 1) * n_bb
    calls = []
    bb.register_forward_hook(lambda m, args, out: calls.append(args[0].shape[0]))
    obs = make_batch(f, 2, prev_cameras=policy.prev_cameras)
    with torch.no_grad():
        cur, prev = policy.backbone_features(obs)
        # one pass over 2 frames per camera (+ the previous frame of corract's camera)
        assert calls == [2 * len(f.cameras) + 2 * len(policy.prev_cameras)]
        for c in f.cameras:  # eval-mode BatchNorm: batching the cameras changes nothing
            alone = bb(policy.norm_image(obs["images"][c]))
            torch.testing.assert_close(cur[c], alone, rtol=1e-5, atol=1e-5)
        for c in policy.prev_cameras:
            alone = bb(policy.norm_image(obs["prev_images"][c]))
            torch.testing.assert_close(prev[c], alone, rtol=1e-5, atol=1e-5)


def test_make_policy_errors(smoke_features) -> None:
    p = compose_params("smoke")
    with pytest.raises(KeyError, match="unknown policy"):
        make_policy("nope", p.policy_config("act"), smoke_features, None)
    with pytest.raises(TypeError, match="ACTConfig"):
        make_policy("act", p.policy_config("dp"), smoke_features, None)
    with pytest.raises(ValueError, match=r"stats\['qpos_std'\]: expected shape"):
        make_policy(
            "act",
            p.policy_config("act"),
            smoke_features,
            {"qpos_mean": [0] * 7, "qpos_std": [1] * 3},
        )
    with pytest.raises(ValueError, match="horizon"):
        cfg = dataclasses.replace(p.policy_config("dp"), horizon=16)
        make_policy("dp", cfg, smoke_features, None)  # smoke serves chunks of 10


def test_features_take_any_camera_names_in_their_own_order(smoke_features) -> None:
    """A real robot's cameras and dims (the store's): accepted as given; the order is kept."""
    from corract.policies import PolicyFeatures

    cams = ("cam_right_wrist", "cam_high", "cam_left_wrist")
    f = dataclasses.replace(
        smoke_features, cameras=cams, correlation_camera="cam_high", state_dim=14, action_dim=14
    )
    assert f.cameras == cams
    policy = make_policy("act", compose_params("smoke").policy_config("act"), f, None)
    assert list(policy.backbones) == list(cams)
    for bad, match in (
        (("cam_high", "cam_high"), "distinct camera names"),
        (("cam.high",), r"may not contain '\.' or '/'"),
        (("cam_low",), "correlation_camera: 'cam_high' is not among"),
    ):
        with pytest.raises(ValueError, match=match):
            PolicyFeatures(**{**dataclasses.asdict(f), "cameras": bad})


def test_shift_moves_current_and_previous_frames_alike_in_training_only(
    smoke_features, make_batch
) -> None:
    """`shift_pixels` s: each sample's images are the originals moved by one (dy, dx) in -s..s
    with edges replicated, the same for a camera's current and previous frame (no fake motion);
    evaluation never shifts."""
    policy = _policy("corract", "smoke", smoke_features, shift_pixels=2)
    batch = make_batch(smoke_features, 4, prev_cameras=policy.prev_cameras)
    torch.manual_seed(0)
    out = policy.shifted(batch)
    cam = smoke_features.correlation_camera

    def moved(x, dy, dx):  # (3, H, W) moved by (dy, dx), edges replicated
        h, w = x.shape[-2:]
        rows = (torch.arange(h) + dy).clamp(0, h - 1)
        cols = (torch.arange(w) + dx).clamp(0, w - 1)
        return x[:, rows][:, :, cols]

    offsets = [(dy, dx) for dy in range(-2, 3) for dx in range(-2, 3)]
    seen = set()
    for i in range(4):
        found = [
            o
            for o in offsets
            if torch.equal(out["images"][cam][i], moved(batch["images"][cam][i], *o))
        ]
        assert len(found) == 1, found  # random images: exactly one offset fits
        assert torch.equal(
            out["prev_images"][cam][i], moved(batch["prev_images"][cam][i], *found[0])
        )
        seen.add(found[0])
    assert seen != {(0, 0)}  # it does move
    assert batch["images"][cam].shape == out["images"][cam].shape

    calls = []
    policy.shifted = lambda b: calls.append(1) or b
    policy.eval()
    policy.compute_loss(batch)
    assert calls == []  # validation and inference see the frames as they are
    policy.train()
    policy.compute_loss(batch)
    assert calls == [1]
    with pytest.raises(ValueError, match="shift_pixels"):
        _policy("act", "smoke", smoke_features, shift_pixels=-1)
