"""The policy interface every policy implements, its input features and normalisation.

Batches (training) and observations (inference) are dicts of RAW values (see the data contract):
`qpos` (B, D), `prev_qpos` (B, D), `images` {cam: uint8 (B, 3, H, W)}, `prev_images` {cam: ...}
for `policy.prev_cameras`, and for training `action` (B, k, D), `action_is_pad` bool (B, k).
Policies normalise qpos/action with mean/std buffers and images /255 then with ImageNet mean/std.

Relative actions (`config.relative_dims`): for those dims the network predicts a_{t+j} - qpos_t,
normalised by the pair cache's `delta_*` statistics, and `predict_action_chunk` adds qpos_t back,
so every caller still sees absolute targets. Over a 2-s chunk the offsets spread 2-7x less than
the absolute joint targets (the cpu profile's demonstrations), so one normalised unit of error is
that much less in radians.

State velocity (`config.state_velocity`, ACT and corract): the state input is qpos_t and the step
qpos_t - qpos_{t-gap} (from `prev_qpos`, edge-padded at the episode start as the previous frame
is), the step normalised by the pair cache's `qstep_*` statistics. A policy whose targets are
offsets cannot hold still without seeing that the arm still moves.

State effort (`config.state_effort`, ACT and corract): the listed dims of `effort` (B, E), the
joint torques and the finger force a PIPER reports, normalised by the pair cache's `effort_*`
statistics, follow qpos (and the step) in the state. The finger force says whether the gripper
holds the fin, which its opening alone barely shows (20.1 mm on the fin, 27 mm just before).

Grip clock (`config.grip_clock_seconds` > 0, ACT and corract): `grip_seconds` (B,), the seconds
since the finger force first reached `config.grip_onset_force` (`corract.data.grip`; the pair
cache serves it, the closed loop counts it), capped at `grip_clock_seconds` and scaled to [0, 1],
comes last in the state.
"""

from __future__ import annotations

import dataclasses
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from corract.config import InferenceConfig
from corract.policies.aggregation import TemporalAggregator

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
STAT_KEYS = ("qpos_mean", "qpos_std", "action_mean", "action_std")
DELTA_STAT_KEYS = ("delta_mean", "delta_std")
STEP_STAT_KEYS = ("qstep_mean", "qstep_std")
EFFORT_STAT_KEYS = ("effort_mean", "effort_std")


@dataclass(frozen=True)
class PolicyFeatures:
    """Shared input/output facts, from the DataModule (never duplicated in policy configs).

    They come from the pair cache, hence from the episode store: camera names and their order,
    state and action dimensions are whatever the demonstrations have. A policy file records them
    (`features` in `policy_payload`), so evaluation and inference check what they feed it.
    """

    cameras: tuple[str, ...]
    image_height: int
    image_width: int
    state_dim: int
    action_dim: int
    chunk_size: int
    correlation_camera: str
    fps: float

    def __post_init__(self) -> None:
        cams = tuple(self.cameras)
        object.__setattr__(self, "cameras", cams)
        # any names (the store's); their order is the order of the visual tokens / features
        if (
            not cams
            or len(set(cams)) != len(cams)
            or not all(isinstance(c, str) and c for c in cams)
        ):
            raise ValueError(f"features.cameras: expected distinct camera names, got {cams}")
        bad = [c for c in cams if "." in c or "/" in c]
        if bad:  # module names (one backbone per camera) and Zarr array names
            raise ValueError(f"features.cameras: names may not contain '.' or '/', got {bad}")
        if self.correlation_camera not in cams:
            raise ValueError(
                f"features.correlation_camera: {self.correlation_camera!r} is not among {cams}"
            )
        for name in ("image_height", "image_width", "state_dim", "action_dim", "chunk_size"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"features.{name}: expected a positive integer")
        if self.fps <= 0:
            raise ValueError("features.fps: expected a positive number")

    @classmethod
    def from_any(cls, features: PolicyFeatures | dict[str, Any]) -> PolicyFeatures:
        if isinstance(features, PolicyFeatures):
            return features
        known = {f.name for f in dataclasses.fields(cls)}
        missing = sorted(known - set(features))
        if missing:
            raise ValueError(f"features: missing key(s) {missing}")
        return cls(**{k: features[k] for k in known})


def _stat(stats: dict[str, Any] | None, key: str, dim: int, default: float) -> Tensor:
    if stats is None:
        return torch.full((dim,), default)
    if key not in stats:
        raise ValueError(f"stats: missing {key!r}; expected keys {STAT_KEYS}")
    t = torch.as_tensor(np.asarray(stats[key], dtype=np.float32))
    if t.shape != (dim,):
        raise ValueError(f"stats[{key!r}]: expected shape ({dim},), got {tuple(t.shape)}")
    if key.endswith("_std") and bool((t <= 0).any()):
        raise ValueError(f"stats[{key!r}]: std must be positive")
    return t


def relative_dims(config: Any, features: PolicyFeatures) -> tuple[int, ...]:
    """`config.relative_dims`, checked: distinct action dims that the state also has."""
    dims = tuple(int(d) for d in getattr(config, "relative_dims", ()) or ())
    top = min(features.action_dim, features.state_dim)
    if len(set(dims)) != len(dims) or any(not 0 <= d < top for d in dims):
        raise ValueError(
            f"relative_dims: expected distinct dims in [0, {top}) (each an action dim with a "
            f"matching qpos dim), got {list(dims)}"
        )
    return dims


def need_stats(
    stats: dict[str, Any] | None,
    keys: tuple[str, ...],
    setting: str = "relative_dims",
    what: str = "a_{t+j} - qpos_t",
) -> None:
    """Refuse stats that lack `keys`: statistics of `what` that `setting` normalises by and that
    pair caches built before them do not have (delta for relative_dims, qstep for
    state_velocity)."""
    missing = [k for k in keys if stats is not None and k not in stats]
    if missing:
        raise ValueError(
            f"stats: missing {missing}: a policy with {setting} needs the statistics of "
            f"{what}, which pair caches built before them lack: rebuild the cache with "
            "`corract data pairs`"
        )


class Policy(nn.Module):
    """Base class: normalisation buffers, inference bookkeeping, optimiser groups.

    Subclasses implement `compute_loss` and `predict_action_chunk` (and may override
    `select_action`, `prev_cameras`, `reset`, `on_train_step_end`).
    """

    name: str = ""

    def __init__(
        self,
        config: Any,
        features: PolicyFeatures | dict[str, Any],
        stats: dict[str, Any] | None,
        inference: InferenceConfig | None = None,
    ) -> None:
        super().__init__()
        self.config = config
        self.features = PolicyFeatures.from_any(features)
        self.inference = inference or InferenceConfig()
        f = self.features
        self.register_buffer("qpos_mean", _stat(stats, "qpos_mean", f.state_dim, 0.0))
        self.register_buffer("qpos_std", _stat(stats, "qpos_std", f.state_dim, 1.0))
        self.register_buffer("action_mean", _stat(stats, "action_mean", f.action_dim, 0.0))
        self.register_buffer("action_std", _stat(stats, "action_std", f.action_dim, 1.0))
        self.relative_dims = relative_dims(config, f)
        mask = torch.zeros(f.action_dim)
        mask[list(self.relative_dims)] = 1.0
        self.register_buffer("relative_mask", mask, persistent=False)  # (D,) 1 where relative
        if self.relative_dims:
            need_stats(stats, DELTA_STAT_KEYS)
            self.register_buffer("delta_mean", _stat(stats, "delta_mean", f.action_dim, 0.0))
            self.register_buffer("delta_std", _stat(stats, "delta_std", f.action_dim, 1.0))
        self.state_velocity = bool(getattr(config, "state_velocity", False))
        if self.state_velocity:
            need_stats(stats, STEP_STAT_KEYS, "state_velocity", "qpos_t - qpos_{t-gap}")
            self.register_buffer("qstep_mean", _stat(stats, "qstep_mean", f.state_dim, 0.0))
            self.register_buffer("qstep_std", _stat(stats, "qstep_std", f.state_dim, 1.0))
        self.state_effort = tuple(int(d) for d in getattr(config, "state_effort", ()) or ())
        if self.state_effort:
            what = "the efforts (a cache of a store that has them)"
            need_stats(stats, EFFORT_STAT_KEYS, "state_effort", what)
            # the efforts' width is the store's; without stats (random weights: benches) one
            # effort per state dim, as the bench's joints have
            n = len(stats["effort_mean"]) if stats is not None else f.state_dim
            if len(set(self.state_effort)) != len(self.state_effort) or not all(
                0 <= d < n for d in self.state_effort
            ):
                raise ValueError(
                    f"state_effort: expected distinct dims in [0, {n}) (the efforts' dims), "
                    f"got {list(self.state_effort)}"
                )
            self.register_buffer("effort_mean", _stat(stats, "effort_mean", n, 0.0))  # (E,)
            self.register_buffer("effort_std", _stat(stats, "effort_std", n, 1.0))
        self.grip_clock = float(getattr(config, "grip_clock_seconds", 0.0) or 0.0)
        # the onset the pair cache and the closed loop count the clock from; None: no clock
        self.grip_onset = float(config.grip_onset_force) if self.grip_clock > 0 else None
        self.register_buffer(
            "img_mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False
        )
        self.register_buffer(
            "img_std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False
        )
        self._queue: deque[Tensor] = deque()
        self.set_inference(self.inference)

    def set_inference(self, inference: InferenceConfig) -> None:
        """Use these execution settings from now on (temporal aggregation, its k and convention,
        actions per chunk). A policy file stores the settings it was trained with; evaluation
        applies the ones in params instead, so changing them does not mean retraining."""
        self.inference = inference
        self._queue.clear()
        self._aggregator = TemporalAggregator(
            self.features.chunk_size, inference.agg_k, inference.agg_convention
        )

    # ----- normalisation -------------------------------------------------------------------
    def stats(self) -> dict[str, list[float]]:
        keys = STAT_KEYS + (DELTA_STAT_KEYS if self.relative_dims else ())
        keys += STEP_STAT_KEYS if self.state_velocity else ()
        keys += EFFORT_STAT_KEYS if self.state_effort else ()
        return {k: getattr(self, k).tolist() for k in keys}

    def norm_qpos(self, q: Tensor) -> Tensor:
        return (q - self.qpos_mean) / self.qpos_std

    @property
    def state_input_dim(self) -> int:
        """Width of `state_input`: D (2 D with `state_velocity`) plus len(state_effort), plus 1
        with the grip clock."""
        d = self.features.state_dim * (2 if self.state_velocity else 1) + len(self.state_effort)
        return d + (1 if self.grip_clock > 0 else 0)

    def state_input(self, obs: dict[str, Any]) -> Tensor:
        """The normalised state (B, state_input_dim): qpos, then the step since t - gap, then the
        efforts of `state_effort`."""
        parts = [self.norm_qpos(obs["qpos"])]  # (B, D)
        if self.state_velocity:
            if "prev_qpos" not in obs:
                raise KeyError(f"prev_qpos: policy {self.name} with state_velocity needs it")
            parts.append((obs["qpos"] - obs["prev_qpos"] - self.qstep_mean) / self.qstep_std)
        if self.state_effort:
            if "effort" not in obs:
                raise KeyError(f"effort: policy {self.name} with state_effort needs it")
            dims = list(self.state_effort)
            e = (obs["effort"] - self.effort_mean) / self.effort_std  # (B, E)
            parts.append(e[:, dims])  # (B, len(state_effort))
        if self.grip_clock > 0:
            if "grip_seconds" not in obs:
                raise KeyError(f"grip_seconds: policy {self.name} with grip_clock_seconds needs it")
            clock = obs["grip_seconds"].to(parts[0].dtype).clamp(0.0, self.grip_clock)  # (B,)
            parts.append(clock[:, None] / self.grip_clock)  # (B, 1) in [0, 1]
        return torch.cat(parts, dim=-1) if len(parts) > 1 else parts[0]

    def mixed(self, absolute: str, delta: str) -> Tensor:
        """A (D,) statistic: the `delta` buffer on the relative dims, `absolute` elsewhere."""
        if not self.relative_dims:
            return self.get_buffer(absolute)
        m = self.relative_mask
        return m * self.get_buffer(delta) + (1 - m) * self.get_buffer(absolute)

    def action_offset(self, qpos: Tensor | None) -> Tensor | float:
        """What the network's actions are relative to: qpos_t on `relative_dims`, (B, 1, D)."""
        if not self.relative_dims:
            return 0.0
        if qpos is None:
            raise ValueError(f"policy {self.name}: relative_dims need the qpos of the sample")
        off = torch.zeros(
            qpos.shape[0], 1, self.features.action_dim, dtype=qpos.dtype, device=qpos.device
        )
        dims = list(self.relative_dims)
        off[:, 0, dims] = qpos[:, dims]
        return off

    def norm_action(self, a: Tensor, qpos: Tensor | None = None) -> Tensor:
        """Absolute actions (B, k, D) -> the network's targets (relative where configured)."""
        mean, std = self.mixed("action_mean", "delta_mean"), self.mixed("action_std", "delta_std")
        return (a - self.action_offset(qpos) - mean) / std

    def unnorm_action(self, a: Tensor, qpos: Tensor | None = None) -> Tensor:
        """The network's outputs (B, k, D) -> absolute actions."""
        mean, std = self.mixed("action_mean", "delta_mean"), self.mixed("action_std", "delta_std")
        return a * std + mean + self.action_offset(qpos)

    def norm_image(self, img: Tensor) -> Tensor:
        """uint8 (B, 3, H, W) -> float, /255 then ImageNet mean/std."""
        if img.dim() != 4 or img.shape[1] != 3:
            raise ValueError(f"images: expected (B, 3, H, W), got {tuple(img.shape)}")
        x = img.to(self.img_mean.dtype) / 255.0 if img.dtype == torch.uint8 else img.float()
        return (x - self.img_mean) / self.img_std

    def check_images(self, images: dict[str, Tensor], cams: tuple[str, ...], key: str) -> None:
        missing = [c for c in cams if c not in images]
        if missing:
            raise KeyError(f"{key}: missing camera(s) {missing}; policy {self.name} needs {cams}")
        h, w = self.features.image_height, self.features.image_width
        for c in cams:
            if tuple(images[c].shape[-2:]) != (h, w):
                raise ValueError(
                    f"{key}[{c}]: expected images of {h}x{w}, got {tuple(images[c].shape[-2:])}"
                )

    # ----- interface -----------------------------------------------------------------------
    @property
    def prev_cameras(self) -> tuple[str, ...]:
        """Cameras whose frame at t - gap the policy needs (`prev_images`)."""
        return ()

    @property
    def execution(self) -> tuple[bool, int]:
        """How chunks are executed: (temporal aggregation, actions run per chunk without it).

        `select_action` follows it; so does the closed loop of `corract.rollout`.
        """
        return self.inference.temporal_agg, self.inference.n_action_steps

    def compute_loss(self, batch: dict[str, Any]) -> dict[str, Tensor]:
        raise NotImplementedError

    def predict_action_chunk(self, obs: dict[str, Any]) -> Tensor:
        raise NotImplementedError

    @torch.no_grad()
    def select_action(self, obs: dict[str, Any]) -> Tensor:
        """The action to execute now, (B, D): temporal aggregation or a queue (`execution`)."""
        aggregate, n_steps = self.execution
        if aggregate:
            return self._aggregator(self.predict_action_chunk(obs))
        if not self._queue:
            chunk = self.predict_action_chunk(obs)  # (B, k, D)
            n = min(n_steps, chunk.shape[1])
            self._queue.extend(chunk[:, i] for i in range(n))
        return self._queue.popleft()

    def reset(self) -> None:
        """Forget inference history (call at the start of every episode)."""
        self._queue.clear()
        self._aggregator.reset()

    def on_train_step_end(self) -> None:
        """Hook after each optimiser step (DP updates its EMA here)."""

    def param_groups(self, lr: float, lr_backbone: float, weight_decay: float) -> list[dict]:
        """AdamW groups: parameters under a `backbones` module get `lr_backbone`."""
        backbone, rest = [], []
        for name, p in self.named_parameters():
            if not p.requires_grad:
                continue
            (
                backbone if ".backbones." in f".{name}" or name.startswith("backbones.") else rest
            ).append(p)
        groups = [{"params": rest, "lr": lr, "weight_decay": weight_decay, "name": "main"}]
        if backbone:
            groups.append(
                {
                    "params": backbone,
                    "lr": lr_backbone,
                    "weight_decay": weight_decay,
                    "name": "backbone",
                }
            )
        return groups


def make_policy(
    name: str,
    config: Any,
    features: PolicyFeatures | dict[str, Any],
    stats: dict[str, Any] | None,
    inference: InferenceConfig | None = None,
    pretrained: bool = True,
) -> Policy:
    """Build the registered policy `name`.

    Args:
        pretrained: load `config.backbone_weights` if set (False when a checkpoint's state_dict
            will overwrite them anyway, see `load_policy`).
    """
    from corract.policies.registry import get_policy_entry

    entry = get_policy_entry(name)
    if not isinstance(config, entry.config_cls):
        raise TypeError(
            f"policy {name}: expected a {entry.config_cls.__name__}, got {type(config)}"
        )
    run_config = config
    if not pretrained and getattr(config, "backbone_weights", None):
        run_config = dataclasses.replace(config, backbone_weights=None)
    policy = entry.policy_cls(run_config, features, stats, inference)
    policy.config = config
    return policy
