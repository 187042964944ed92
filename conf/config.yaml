# corract parameters: the defaults. Composed with Hydra into params.yaml (the file every command
# and DVC stage reads) by `corract params use PROFILE [--set key=value ...]` or by
# `dvc exp run [-S profile=P] [-S key=value ...]` (hydra is enabled in .dvc/config). Do not edit
# params.yaml: edit here or in conf/profile/, then recompose.
#
# A profile (conf/profile/<name>.yaml) overrides these defaults key by key; the defaults list
# picks one. Profiles:
#   smoke: tiny, for tests; the whole pipeline in a few minutes on 2 cores.
#   cpu:   the whole study on a 2-core machine (the default).
#   paper: the paper's sizes (480x640 images, 15x20x512 features, 1502 tokens), for one GPU.
# A key set on the command line (`-S train.epochs=5`, `--set train.epochs=5`) is applied after
# the profile, so it wins.
defaults:
  - _self_
  - profile: cpu

profile: ???  # set by the chosen profile file (its name)
seed: 0  # the demonstrations, the train/val split and (unless train.seed) training

sim:
  physics_hz: 240
  control_hz: 10
  image_height: 96
  image_width: 128
  episode_seconds: 30.0
  # MASD (rad/s^2) is taken over the executed targets at control_hz; the paper gives no rate.
  # The same per-step jitter reads rate^2 larger: 9x at 30 Hz (the paper profile) vs 10 Hz, so
  # these limits are stricter there (see sim/task.py).
  masd_limits: {j1: 0.178, j2: 0.255}
  rest_speed: 0.001
  rest_hold_seconds: 1.0
  target_speed_range: [0.006, 0.012]
  # start region of the workpiece centre (m), heading cone around -x (deg), initial yaw (+-deg)
  target_start_x: [0.45, 0.55]
  target_start_y: [-0.08, 0.08]
  heading_cone_deg: 20.0
  target_yaw_range_deg: 30.0
  workspace_x: [0.15, 0.8]  # the target is lost outside this box (m)
  workspace_y: [-0.3, 0.3]
  grasp_constraint: true  # stabilise real two-finger grasps (see sim/platform.py)
  cameras: [global_front, global_side, hand_eye]

data:
  train_scenario: standard
  episodes: 50
  workers: 2
  keep_failed: false
  # DART noise while recording: the arm executes the expert's joint targets plus a smooth
  # perturbation (std rad per arm joint, low-pass time constant tau s); the stored actions stay
  # the expert's, so the demonstrations show recoveries. std 0: none.
  record_noise: {std: 0.0, tau: 2.0, release_tau: null}  # release_tau: decay once the expert closes the gripper (null: tau)
  # which of the target's two fins the expert takes: random (per episode seed: two modes in the
  # demonstrations) or nearest (to the tool at the start: one rule the images show)
  expert_feature: random
  # seconds over which the expert brings the held target to rest after the grasp
  expert_brake_seconds: 3.0
  # seconds a demonstration goes on recording the held target at rest before it ends (null: the
  # success criterion's sim.rest_hold_seconds)
  record_hold_seconds: null
  image_height: 96
  image_width: 128
  correlation_camera: global_front
  cameras: null  # the store's cameras in store order; or a list: those, in that order
  pair_gap: 1
  chunk_size: 20
  std_min: 0.01
  val_fraction: 0.1
  in_memory: auto  # load the pair cache into memory: auto (if under in_memory_max_gb) | always | never
  in_memory_max_gb: 4.0
  loader_workers: 1

# Policy sizes. Defaults here are the papers' (ACT / this paper / diffusion_policy); profiles
# (conf/profile/) shrink them. Shared facts (chunk size k, image size, cameras) come from `data:`.
policy:
  act: &act_paper
    d_model: 512
    dim_feedforward: 3200
    n_heads: 8
    n_encoder_layers: 4
    n_decoder_layers: 7
    n_vae_encoder_layers: 4
    latent_dim: 32
    kl_weight: 10.0
    dropout: 0.1
    backbone_layers: 4  # full ResNet-18: 32x down, 512 channels (480x640 -> 15x20x512)
    backbone_weights: null  # path to a torchvision resnet18 state_dict; null: from scratch
    backbone_norm: batch
    shared_backbone: false  # true: one ResNet-18 for the three cameras (as ACT's code)
    pre_norm: false  # ACT uses post-norm layers
    query_pos: fixed
    # action dims predicted as offsets from the current qpos (a_{t+j} - qpos_t); []: absolute,
    # as ACT's and diffusion_policy's code
    relative_dims: []
    # true: the proprio token also reads the step qpos_t - qpos_{t-gap}; false: qpos only (ACT)
    state_velocity: false
    # dims of the efforts the proprio token also reads (J1..J6 torques, then the finger force:
    # 6); []: none (ACT)
    state_effort: []
    # training only: each sample's images shifted by up to this many pixels (replicate padding;
    # a camera's current and previous frames alike); 0: none (ACT)
    shift_pixels: 0
    # > 0: the proprio token also reads the grip clock (seconds since the finger force first
    # reached grip_onset_force N, corract/data/grip.py), capped at this many seconds; 0: none
    # (ACT)
    grip_clock_seconds: 0.0
    grip_onset_force: 3.0
    # > 0: the loss also fits the chunk's step-to-step differences (L1, this weight); 0 (ACT)
    motion_weight: 0.0
    # non-empty: a learned hold on these action dims (the arm: [0, 1, 2, 3, 4, 5]): a head
    # predicts where the demonstration is at rest for good (targets within hold_rest_rad to the
    # episode's end), and from the first query it predicts so, the policy keeps those dims at
    # that step's targets (corract/policies/act/config.py); []: none (ACT)
    hold_dims: []
    hold_rest_rad: 0.005
    hold_weight: 1.0
    hold_threshold: 0.5
  corract:
    <<: *act_paper
    n_cost_latents: 2
    n_cost_blocks: 3
    cost_scale: true
    cost_cnn_layers: null  # derived from the feature map (3 at 15x20: -> 7x10 -> 3x5 -> 2x3)
    cost_kernel: 6  # paper: 6x6 stride-2 convolutions
  dp:
    horizon: 16
    n_obs_steps: 2
    n_action_steps: 8
    down_dims: [512, 1024, 2048]
    kernel_size: 5
    n_groups: 8
    diffusion_step_embed_dim: 128
    pooling: spatial_softmax
    n_keypoints: 32
    backbone_layers: 4
    backbone_norm: group
    backbone_weights: null
    crop_ratio: 0.9  # random crop at training, centre crop at inference (CropRandomizer)
    normalization: limits  # qpos/action [min, max] -> [-1, 1]; clip_sample clips there
    limits_min_range: 0.02  # floor on max - min (a constant dim maps to 0)
    relative_dims: []  # as policy.act.relative_dims
    num_train_timesteps: 100
    num_inference_steps: 100
    scheduler: ddpm
    beta_schedule: squaredcos_cap_v2
    beta_start: 1.0e-4  # linear schedule only
    beta_end: 0.02
    clip_sample: true
    clip_sample_range: 1.0
    # EMA with diffusion_policy's power schedule: decay = 1 - (1 + step / inv_gamma) ** -power
    use_ema: true
    ema_power: 0.75
    ema_inv_gamma: 1.0
    ema_min_decay: 0.0
    ema_max_decay: 0.9999
    ema_update_after_step: 0

# Training (corract/train.py). Seeded with `seed` (no per-policy offset: every policy sees the
# same split and batch order). Multi-GPU: accelerator gpu, devices N, strategy ddp, under torchrun.
train:
  epochs: 20
  max_steps: -1  # -1: no limit
  # the training seed (weights, noise, batch order); null: `seed`. The demonstrations and the
  # train/val split keep `seed`, so a sweep over train.seed retrains on the same data.
  seed: null
  batch_size: 16
  accelerator: cpu
  devices: 1
  strategy: auto
  num_nodes: 1
  precision: 32-true
  deterministic: true
  limit_val_batches: 1.0
  log_every_n_steps: 10
  sanity_val_steps: 2  # validation batches run before training, to fail early
  # Resume: last.ckpt in models/<policy>.lightning/ (a persistent DVC output), written every
  # checkpoint_every_n_steps optimizer steps (0: at every epoch end) and at the end of the run; a
  # run resumes from it when it was made with the same configuration (not counting epochs and
  # max_steps), else trains from scratch and says why.
  checkpoint_every_n_steps: 0
  resume: true
  # Closed-loop evaluation during training: every eval_every_epochs epochs (0: off) a few
  # episodes of eval_scenario (eval.workers workers, latency 0), logged as eval/success at the
  # step. Off by default (each episode costs a full 30 s rollout); the cpu profile turns it on. Seeds from
  # eval_seed_offset: validation seeds, apart from the demonstrations' (seed + 0..episodes-1)
  # and the test seeds (eval.seed_offset), so this curve never looks at the test episodes.
  eval_every_epochs: 0
  eval_episodes: 3
  eval_scenario: standard
  eval_seed_offset: 50000
  # Chunk steps past a demonstration's end (the last action repeats there): mask = left out of
  # the loss (ACT's, the default); hold = trained on as holding the last action (a demonstration
  # here ends at rest and the expert then holds; see TrainConfig.end_padding).
  end_padding: mask
  # Optimisation per policy: AdamW, lr (lr_backbone: the backbones' rate, null = lr), betas, eps,
  # weight_decay, scheduler constant | cosine (per step, to 0 at the last step) after
  # warmup_steps of linear warm-up, grad_clip (max norm, 0: off). Defaults: each method's
  # reference recipe (registered with the policy: corract/policies/{act,dp}/config.py). Image
  # augmentation belongs to the policy (policy.dp.crop_ratio): inference crops too.
  recipe:
    act: &act_recipe  # ACT: constant 1e-5 (backbone 1e-5 fine-tunes ImageNet weights), wd 1e-4
      {optimizer: adamw, lr: 1.0e-5, lr_backbone: 1.0e-5, betas: [0.9, 0.999], eps: 1.0e-8,
       weight_decay: 1.0e-4, scheduler: constant, warmup_steps: 0, grad_clip: 0.0}
    corract: *act_recipe  # the paper trains corract as ACT
    dp:  # diffusion_policy: 1e-4 on all weights, cosine after 500 warm-up steps
      {optimizer: adamw, lr: 1.0e-4, lr_backbone: null, betas: [0.95, 0.999], eps: 1.0e-8,
       weight_decay: 1.0e-6, scheduler: cosine, warmup_steps: 500, grad_clip: 0.0}

inference:
  temporal_agg: true
  agg_k: 0.01
  agg_convention: paper
  n_action_steps: 1  # without aggregation: actions run from each chunk before the next query

# Closed-loop evaluation (`corract eval`, stage evaluate). Seeds start at seed_offset, apart from
# the demonstrations' seeds. Latency per policy: the bench stage's measurement unless set here.
eval:
  policies: [act, corract, dp]
  scenarios: [standard, low_light, camera_occlusion, target_occlusion, target_maneuver,
              monte_carlo, grayscale]
  episodes: 20  # per policy and main scenario
  grid_episodes: 1  # per cell of monte_carlo / grayscale
  max_cells: null  # at most this many cells per grid, evenly spread (null: every cell)
  seed_offset: 100000  # evaluation seeds never overlap the training seeds
  workers: 2
  keep_traces: 3
  videos: 1
  latency_ms: {}

# The satellite under the arm (corract/spacecraft.py, stage limits): the paper's 300 kg base and
# 0.1 N m reaction wheels; alpha_max = wheel_torque / I_eq at full extension.
spacecraft:
  base_mass: 300.0
  wheel_torque: 0.1
  joints: [joint1, joint2]

paths:
  episodes_dir: data/episodes
  store: data/episodes.zarr
  pairs: data/pairs.zarr
  models_dir: models
  eval_dir: results/eval
  report_dir: results/report
  bench_dir: results/bench
  mlflow_db: mlflow.db
