"""params.yaml -> typed, validated dataclasses (conf/ -> params.yaml is corract/compose.py).

- `load_params(path)` reads a resolved params file (default: params.yaml in the current working
  directory): no profile merging, no environment variable.
- `corract.compose.compose_params(profile, overrides)` composes conf/ (Hydra, as DVC does) in
  memory, for tests and `--profile` options.

Both build the sections below; every unknown key or bad value is a `ConfigError` naming the file
and the dotted key. Every path (params file, conf/, the `paths:` section) resolves against the
current working directory.
"""

from __future__ import annotations

import dataclasses
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from corract.schema import ConfigError, build
from corract.spacecraft import SpacecraftConfig
from sim.config import SimConfig

# Relative on purpose: the current working directory's (a `dvc exp run --temp` / `--queue` copy
# of the workspace reads and writes its own files).
DEFAULT_PARAMS = Path("params.yaml")
DEFAULT_CONF = Path("conf")
_PROFILE_NAME = re.compile(r"[A-Za-z0-9_-]+")


@dataclass(frozen=True)
class NoiseConfig:
    """DART noise while recording (corract/data/record.py, `JointNoise`): a smooth perturbation of
    the executed joint targets; the stored actions stay the expert's."""

    std: float = 0.0  # rad, stationary std per arm joint; 0: no noise (plain demonstrations)
    tau: float = 2.0  # s, time constant of its two low-pass filters (accelerations ~ std / tau^2)
    # s, time constant of its decay once the expert starts closing the gripper; null: tau. A
    # short one (0.3 s) has the arm back on the expert's path before the fingers touch: the
    # joint offset at rest is then 1.0 mrad (clean data 0.3, tau 2 s 9.2; results/velocity).
    release_tau: float | None = None

    def __post_init__(self) -> None:
        if not (self.std >= 0.0 and self.tau > 0.0):
            raise ValueError(f"record_noise: expected std >= 0 and tau > 0, got {self}")
        if self.release_tau is not None and not self.release_tau > 0.0:
            raise ValueError(f"record_noise.release_tau: expected null or > 0, got {self}")


@dataclass(frozen=True)
class DataConfig:
    """Demonstrations, the Zarr store and the frame-pair cache."""

    train_scenario: str = "standard"
    episodes: int = 50
    workers: int = 2
    keep_failed: bool = False
    record_noise: NoiseConfig = NoiseConfig()
    # which fin the expert takes (sim.expert.ExpertSettings.feature_choice): "random" per episode
    # seed (two modes in the demonstrations) or "nearest" to the tool at the start (one rule)
    expert_feature: Literal["random", "nearest"] = "random"
    # seconds over which the expert brings the held target to rest after the grasp
    # (sim.expert.ExpertSettings.brake_seconds)
    expert_brake_seconds: float = 3.0
    # seconds a recording goes on with the held target at rest (None: sim.rest_hold_seconds)
    record_hold_seconds: float | None = None
    image_height: int = 96  # training resolution (frames are resized in the pairs stage)
    image_width: int = 128
    # camera names come from the episode store (any names: a real robot's `cam_high`, ...);
    # checked against the store's cameras by the pairs stage
    correlation_camera: str = "global_front"
    # the cameras trained on, in this order; null: every camera of the store, in store order
    cameras: tuple[str, ...] | None = None
    pair_gap: int = 1  # I_t is paired with I_{t-gap} (paper: consecutive frames)
    chunk_size: int = 20  # k, the action chunk length served with every sample
    std_min: float = 0.01  # normalisation std is clipped from below, as ACT does
    val_fraction: float = 0.1
    in_memory: Literal["auto", "always", "never"] = "auto"
    in_memory_max_gb: float = 4.0
    loader_workers: int = 1

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ValueError("episodes must be at least 1")
        if self.workers < 1:
            raise ValueError("workers must be at least 1")
        if not self.correlation_camera:
            raise ValueError("correlation_camera must be a camera name")
        if self.cameras is not None and (
            not self.cameras or len(set(self.cameras)) != len(self.cameras)
        ):
            raise ValueError(f"cameras: expected null or distinct names, got {self.cameras}")
        if self.cameras is not None and self.correlation_camera not in self.cameras:
            raise ValueError(
                f"correlation_camera {self.correlation_camera!r} is not among cameras "
                f"{self.cameras}"
            )
        if self.pair_gap < 1:
            raise ValueError("pair_gap must be at least 1")
        if self.chunk_size < 1:
            raise ValueError("chunk_size must be at least 1")
        if not self.expert_brake_seconds > 0:
            raise ValueError(
                f"expert_brake_seconds: expected seconds > 0, got {self.expert_brake_seconds}"
            )
        if self.record_hold_seconds is not None and not self.record_hold_seconds > 0:
            hold = self.record_hold_seconds
            raise ValueError(f"record_hold_seconds: expected seconds > 0 or null, got {hold}")
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError("val_fraction must be in [0, 1)")
        if self.image_height < 16 or self.image_width < 16:
            raise ValueError("image_height and image_width must be at least 16")


@dataclass(frozen=True)
class RecipeConfig:
    """One policy's optimisation recipe: AdamW, its learning-rate schedule, gradient clipping.

    Every policy's reference recipe is registered with it (`register_policy(..., recipe=...)`,
    e.g. ACT's in corract/policies/act/config.py) and `train.recipe.<policy>` in params.yaml
    overrides it key by key. Image augmentation is not here: it changes what the network sees at
    inference too (a centre crop), so it is part of the policy's config (`policy.dp.crop_ratio`).
    """

    optimizer: Literal["adamw"] = "adamw"
    lr: float = 1e-4
    # None: the main rate. ACT's 1e-5 backbone rate fine-tunes ImageNet weights; a from-scratch
    # backbone (nothing can be downloaded here) trains at the main rate unless measured otherwise.
    lr_backbone: float | None = None
    betas: tuple[float, float] = (0.9, 0.999)
    eps: float = 1e-8
    weight_decay: float = 1e-4
    # per optimizer step: "constant", or "cosine" decay to 0 at the run's last step (Lightning's
    # estimated_stepping_batches); both after a linear warm-up from 0 over warmup_steps
    scheduler: Literal["constant", "cosine"] = "constant"
    warmup_steps: int = 0
    grad_clip: float = 0.0  # max gradient norm; 0 disables

    def __post_init__(self) -> None:
        if self.lr <= 0:
            raise ValueError("lr must be positive")
        if self.lr_backbone is not None and self.lr_backbone < 0:
            raise ValueError("lr_backbone must be non-negative (or null: the main rate)")
        if not all(0.0 <= b < 1.0 for b in self.betas):
            raise ValueError(f"betas must be in [0, 1), got {list(self.betas)}")
        if self.eps <= 0:
            raise ValueError("eps must be positive")
        if self.weight_decay < 0:
            raise ValueError("weight_decay must be non-negative")
        if self.warmup_steps < 0:
            raise ValueError("warmup_steps must be non-negative")
        if self.grad_clip < 0:
            raise ValueError("grad_clip must be non-negative (0 disables clipping)")

    @property
    def backbone_lr(self) -> float:
        """The backbone group's rate: lr_backbone, or lr when it is null."""
        return self.lr if self.lr_backbone is None else self.lr_backbone


def cpu_has_bf16() -> bool:
    """Whether this CPU computes bf16 in hardware (AMX or AVX512_BF16; Linux /proc/cpuinfo)."""
    try:
        flags = Path("/proc/cpuinfo").read_text().split()
    except OSError:
        return False
    return "amx_bf16" in flags or "avx512_bf16" in flags


@dataclass(frozen=True)
class TrainConfig:
    """Lightning trainer settings shared by every policy, and each policy's recipe."""

    epochs: int = 20
    max_steps: int = -1  # -1: no step limit
    # the training seed (initial weights, dropout, CVAE / diffusion noise, batch order); null:
    # the top-level `seed`. The demonstrations and the train/val split keep the top-level seed,
    # so a sweep over train.seed retrains on the same data (sweeps/seeds.yaml).
    seed: int | None = None
    batch_size: int = 16
    # policy name -> its optimisation recipe; `resolve` fills in every registered policy
    recipe: dict[str, RecipeConfig] = field(default_factory=dict)
    accelerator: str = "cpu"
    devices: int = 1
    strategy: str = "auto"  # "ddp" on a multi-GPU node; launch with torchrun/srun
    num_nodes: int = 1  # machines of a DDP run (torchrun --nnodes / srun -N)
    # Lightning's precision ("32-true", "bf16-mixed", ...) or "auto": bf16-mixed on a GPU with
    # bf16 or a CPU with bf16 hardware (AMX / AVX512_BF16), else 32-true (see resolved_precision)
    precision: str = "32-true"
    limit_val_batches: float = 1.0
    log_every_n_steps: int = 10
    # deterministic kernels where torch has them (ops without one warn, they do not fail)
    deterministic: bool = True
    sanity_val_steps: int = 2  # validation batches run before training, to fail early
    # Resumable training: Lightning's last.ckpt in <models_dir>/<policy>.lightning/, written at
    # every epoch end (0) or every this many optimizer steps (a kill loses at most that many),
    # and at the end of the run. `corract train run` resumes from it when it was made with the
    # same configuration (corract.train.resume_key), else trains from scratch and says why.
    checkpoint_every_n_steps: int = 0
    resume: bool = True
    # Closed-loop evaluation during training (corract.train.ClosedLoopEval): every this many
    # epochs (0: off) eval_episodes episodes of eval_scenario through corract.evaluate
    # (eval.workers workers, latency 0, seeds from eval_seed_offset), logged as eval/success at
    # the step. Validation seeds, apart from the demonstrations' and the test seeds
    # (eval.seed_offset): picking a checkpoint by this curve never looks at the test episodes.
    eval_every_epochs: int = 0
    eval_episodes: int = 3
    eval_scenario: str = "standard"
    eval_seed_offset: int = 50_000
    # Chunk steps past an episode's end (the pair cache repeats the last action there): "mask"
    # leaves them out of the loss (ACT, LeRobot); "hold" trains on them as holding the last
    # action. A demonstration of this bench ends once the target has been at rest for
    # rest_hold_seconds, and the expert then holds, so the repeated action is what it would do;
    # masked, the last k - 1 steps of every chunk taken near the end are never supervised, and
    # those steps are what temporal aggregation averages in while the policy should hold still.
    end_padding: Literal["mask", "hold"] = "mask"

    def resolved_precision(self) -> str:
        """`precision`, with "auto" decided by this machine's hardware.

        Why: emulated bf16 is slower than fp32 (a 2-core Xeon without bf16 instructions trained
        act at 3.6 samples/s in bf16-mixed, 8.7 in fp32), while with AMX it is 1.3-1.6x faster.
        """
        if self.precision != "auto":
            return self.precision
        import torch

        if self.accelerator in ("gpu", "cuda") or (
            self.accelerator == "auto" and torch.cuda.is_available()
        ):
            return "bf16-mixed" if torch.cuda.is_bf16_supported() else "32-true"
        return "bf16-mixed" if cpu_has_bf16() else "32-true"

    def __post_init__(self) -> None:
        if self.epochs < 1:
            raise ValueError("epochs must be at least 1")
        if self.batch_size < 1:
            raise ValueError("batch_size must be at least 1")
        if self.max_steps < -1 or self.max_steps == 0:
            raise ValueError("max_steps must be -1 (no limit) or positive")
        if self.devices < 1:
            raise ValueError("devices must be at least 1")
        if self.num_nodes < 1:
            raise ValueError("num_nodes must be at least 1")
        if self.checkpoint_every_n_steps < 0:
            raise ValueError("checkpoint_every_n_steps must be non-negative (0: epoch ends only)")
        if self.eval_every_epochs < 0 or self.eval_episodes < 1:
            raise ValueError("need eval_every_epochs >= 0 (0: off) and eval_episodes >= 1")
        if self.eval_seed_offset < 0:
            raise ValueError("eval_seed_offset must be non-negative")

    def recipe_for(self, policy: str) -> RecipeConfig:
        """The recipe of `policy` (the registered reference recipe if params name none)."""
        if policy in self.recipe:
            return self.recipe[policy]
        from corract.policies.registry import policy_recipe

        return policy_recipe(policy)


@dataclass(frozen=True)
class InferenceConfig:
    """How a trained policy acts: temporal aggregation of overlapping chunks."""

    temporal_agg: bool = True
    agg_k: float = 0.01
    # "paper": w_i = exp(-k i) with i = 0 the most recent prediction (the paper's wording);
    # "act": i = 0 the oldest prediction (original ACT code).
    agg_convention: Literal["paper", "act"] = "paper"
    # without aggregation: run this many actions of each chunk before querying again
    n_action_steps: int = 1

    def __post_init__(self) -> None:
        if self.agg_k < 0:
            raise ValueError("agg_k must be non-negative")
        if self.n_action_steps < 1:
            raise ValueError("n_action_steps must be at least 1")


@dataclass(frozen=True)
class EvalConfig:
    """Closed-loop evaluation."""

    episodes: int = 20
    policies: list[str] = field(default_factory=lambda: ["act", "corract", "dp"])
    # the seven experiments: five main scenarios, then the two grids
    scenarios: list[str] = field(
        default_factory=lambda: [
            "standard",
            "low_light",
            "camera_occlusion",
            "target_occlusion",
            "target_maneuver",
            "monte_carlo",
            "grayscale",
        ]
    )
    seed_offset: int = 100_000  # evaluation seeds never overlap the training seeds
    grid_episodes: int = 1  # episodes per cell of a grid scenario (monte_carlo, grayscale)
    # at most this many cells of a grid, spread evenly over it (None: every cell); the smoke
    # profile's, so that its pipeline exercises the grid stages in seconds
    max_cells: int | None = None
    # inference latency (ms) per policy; a missing entry: the bench stage's measurement
    latency_ms: dict[str, float] = field(default_factory=dict)
    workers: int = 2
    keep_traces: int = 3  # episodes whose chunks and torques are kept (report figures)
    videos: int = 1  # episodes recorded as mp4

    def __post_init__(self) -> None:
        if self.episodes < 1 or self.grid_episodes < 1:
            raise ValueError("episodes and grid_episodes must be at least 1")
        if self.max_cells is not None and self.max_cells < 1:
            raise ValueError(
                f"max_cells must be at least 1 (or null: every cell), got {self.max_cells}"
            )
        if self.workers < 1:
            raise ValueError("workers must be at least 1")
        if self.keep_traces < 0 or self.videos < 0:
            raise ValueError("keep_traces and videos must be non-negative")
        bad = {k: v for k, v in self.latency_ms.items() if v < 0}
        if bad:
            raise ValueError(f"latency_ms must be non-negative, got {bad}")


@dataclass(frozen=True)
class PathsConfig:
    """Where each stage reads and writes, relative to the current working directory."""

    episodes_dir: str = "data/episodes"
    store: str = "data/episodes.zarr"
    pairs: str = "data/pairs.zarr"
    models_dir: str = "models"
    eval_dir: str = "results/eval"
    report_dir: str = "results/report"
    bench_dir: str = "results/bench"
    mlflow_db: str = "mlflow.db"


@dataclass(frozen=True)
class Params:
    profile: str
    seed: int
    sim: SimConfig
    data: DataConfig
    policy: dict[str, Any]  # name -> that policy's typed config (see corract.policies)
    train: TrainConfig
    inference: InferenceConfig
    eval: EvalConfig
    paths: PathsConfig
    spacecraft: SpacecraftConfig
    source: str = ""  # the file these came from

    @property
    def train_seed(self) -> int:
        """`train.seed`, or the top-level `seed` when it is null."""
        return self.seed if self.train.seed is None else self.train.seed

    def policy_config(self, name: str) -> Any:
        if name not in self.policy:
            raise ConfigError(
                f"{self.source}: policy.{name}: no such policy; known: {sorted(self.policy)}"
            )
        return self.policy[name]


_SECTIONS = {
    "sim": SimConfig,
    "data": DataConfig,
    "train": TrainConfig,
    "inference": InferenceConfig,
    "eval": EvalConfig,
    "paths": PathsConfig,
    "spacecraft": SpacecraftConfig,
}


def _with_reference_recipes(train: Any, known: list[str]) -> Any:
    """`train` with `recipe.<policy>` of every registered policy: its reference recipe updated by
    the keys params give (an unknown policy or key is an error naming it)."""
    from corract.policies.registry import policy_recipe

    if train is not None and not isinstance(train, dict):
        return train  # build() reports the type error
    train = dict(train or {})
    given = train.get("recipe") or {}
    if not isinstance(given, dict):
        raise ConfigError(
            f"train.recipe: expected a mapping of policy name -> recipe, got {given!r}"
        )
    bad = sorted(set(given) - set(known))
    if bad:
        raise ConfigError(f"train.recipe: unknown polic(ies) {bad}; registered: {known}")
    recipes = {}
    for name in known:
        over = given.get(name) or {}
        if not isinstance(over, dict):
            raise ConfigError(f"train.recipe.{name}: expected a mapping, got {over!r}")
        recipes[name] = {**dataclasses.asdict(policy_recipe(name)), **over}
    train["recipe"] = recipes
    return train


def resolve(raw: dict[str, Any], source: str = "params") -> Params:
    """Build `Params` from a resolved mapping (a composed params.yaml)."""
    from corract.policies.registry import policy_config_cls, registered_policies

    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: expected a mapping at the top level")
    if "profiles" in raw:
        raise ConfigError(
            f"{source}: profiles: no longer read here; each profile is conf/profile/<name>.yaml, "
            "and params.yaml is their composition: run `corract params use PROFILE`"
        )
    allowed = {"profile", "seed", "policy", *_SECTIONS}
    unknown = sorted(set(raw) - allowed)
    if unknown:
        raise ConfigError(f"{source}: unknown top-level key(s) {unknown}; known: {sorted(allowed)}")
    profile = raw.get("profile")
    if not isinstance(profile, str) or not _PROFILE_NAME.fullmatch(profile):
        raise ConfigError(
            f"{source}: profile: expected the name of the profile this file was composed with "
            f"(conf/profile/<name>.yaml), got {profile!r}"
        )
    seed = raw.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{source}: seed: expected a non-negative integer, got {seed!r}")
    merged = dict(raw)
    try:
        known = registered_policies()
        merged["train"] = _with_reference_recipes(merged.get("train"), known)
        sections = {name: build(cls, merged.get(name), name) for name, cls in _SECTIONS.items()}
        policy_raw = merged.get("policy") or {}
        if not isinstance(policy_raw, dict):
            raise ConfigError("policy: expected a mapping of policy name -> settings")
        bad = sorted(set(policy_raw) - set(known))
        if bad:
            raise ConfigError(f"policy: unknown polic(ies) {bad}; registered: {known}")
        policy = {
            name: build(policy_config_cls(name), policy_raw.get(name), f"policy.{name}")
            for name in known
        }
    except ConfigError as err:
        raise ConfigError(f"{source}: {err}") from None
    params = Params(profile=profile, seed=seed, policy=policy, source=source, **sections)
    _check_seed_ranges(params)
    return params


def _check_seed_ranges(p: Params) -> None:
    """Demonstrations (seed + 0..data.episodes-1), validation episodes during training
    (train.eval_seed_offset + 0..train.eval_episodes-1) and test episodes (eval.seed_offset +
    0..eval.episodes-1) must use disjoint seeds: an overlap would score a policy on an episode it
    was trained on, or pick a checkpoint by its test score. (Validation only counts when
    train.eval_every_epochs is on.)"""
    ranges = {"demonstrations (seed, data.episodes)": (p.seed, p.data.episodes)}
    if p.train.eval_every_epochs > 0:
        ranges["validation (train.eval_seed_offset, train.eval_episodes)"] = (
            p.train.eval_seed_offset,
            p.train.eval_episodes,
        )
    ranges["test (eval.seed_offset, eval.episodes)"] = (
        p.eval.seed_offset,
        max(p.eval.episodes, p.eval.grid_episodes),
    )
    items = list(ranges.items())
    for i, (name_a, (a, n)) in enumerate(items):
        for name_b, (b, m) in items[i + 1 :]:
            if a < b + m and b < a + n:
                raise ConfigError(
                    f"{p.source}: the seeds of {name_a} [{a}, {a + n}) and of {name_b} "
                    f"[{b}, {b + m}) overlap; move one of the offsets"
                )


def _no_env_profile() -> None:
    if os.environ.get("CORRACT_PROFILE"):
        raise ConfigError(
            "CORRACT_PROFILE is set but no longer read (DVC never saw it). Compose params.yaml "
            "with `corract params use PROFILE` (or `dvc exp run -S profile=PROFILE`), or pass "
            "--profile PROFILE to a command; then unset CORRACT_PROFILE"
        )


def load_params(path: str | os.PathLike | None = None) -> Params:
    """Load a resolved params file (default: params.yaml in the current working directory)."""
    _no_env_profile()
    path = Path(path) if path is not None else DEFAULT_PARAMS
    if not path.is_file():
        raise ConfigError(
            f"{path}: params file not found (compose one with `corract params use PROFILE`)"
        )
    try:
        raw = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML: {err}") from None
    return resolve(raw, source=str(path))
