# GENERATED: the composition of conf/ (profile cpu), fully resolved. Do not edit by hand: edit
# conf/config.yaml or conf/profile/*.yaml, then recompose with `corract params use PROFILE
# [--set key=value ...]`, or let DVC compose it: `dvc exp run -S profile=P -S key=value` (hydra
# is enabled in .dvc/config; a `dvc exp run` rewrites this file without this header).
profile: cpu
seed: 0
sim:
  physics_hz: 240
  control_hz: 10
  image_height: 48
  image_width: 64
  episode_seconds: 30.0
  masd_limits:
    j1: 0.178
    j2: 0.255
  rest_speed: 0.001
  rest_hold_seconds: 1.0
  target_speed_range:
  - 0.006
  - 0.012
  target_start_x:
  - 0.45
  - 0.55
  target_start_y:
  - -0.08
  - 0.08
  heading_cone_deg: 20.0
  target_yaw_range_deg: 30.0
  workspace_x:
  - 0.15
  - 0.8
  workspace_y:
  - -0.3
  - 0.3
  grasp_constraint: true
  cameras:
  - global_front
  - global_side
  - hand_eye
data:
  train_scenario: standard
  episodes: 100
  workers: 2
  keep_failed: false
  record_noise:
    std: 0.01
    tau: 2.0
    release_tau: 0.3
  expert_feature: nearest
  expert_brake_seconds: 0.25
  record_hold_seconds: null
  image_height: 48
  image_width: 64
  correlation_camera: global_front
  cameras: null
  pair_gap: 1
  chunk_size: 20
  std_min: 0.01
  val_fraction: 0.1
  in_memory: auto
  in_memory_max_gb: 4.0
  loader_workers: 1
policy:
  act:
    d_model: 128
    dim_feedforward: 512
    n_heads: 4
    n_encoder_layers: 4
    n_decoder_layers: 7
    n_vae_encoder_layers: 4
    latent_dim: 32
    kl_weight: 10.0
    dropout: 0.1
    backbone_layers: 3
    backbone_weights: null
    backbone_norm: batch
    shared_backbone: true
    pre_norm: false
    query_pos: fixed
    relative_dims: []
    state_velocity: false
    state_effort:
    - 6
    shift_pixels: 0
    grip_clock_seconds: 3.5
    grip_onset_force: 3.0
    motion_weight: 1.0
    hold_dims:
    - 0
    - 1
    - 2
    - 3
    - 4
    - 5
    hold_rest_rad: 0.005
    hold_weight: 1.0
    hold_threshold: 0.5
  corract:
    d_model: 128
    dim_feedforward: 512
    n_heads: 4
    n_encoder_layers: 4
    n_decoder_layers: 7
    n_vae_encoder_layers: 4
    latent_dim: 32
    kl_weight: 10.0
    dropout: 0.1
    backbone_layers: 3
    backbone_weights: null
    backbone_norm: batch
    shared_backbone: true
    pre_norm: false
    query_pos: fixed
    relative_dims: []
    state_velocity: false
    state_effort:
    - 6
    shift_pixels: 0
    grip_clock_seconds: 3.5
    grip_onset_force: 3.0
    motion_weight: 1.0
    hold_dims:
    - 0
    - 1
    - 2
    - 3
    - 4
    - 5
    hold_rest_rad: 0.005
    hold_weight: 1.0
    hold_threshold: 0.5
    n_cost_latents: 2
    n_cost_blocks: 3
    cost_scale: true
    cost_cnn_layers: null
    cost_kernel: 6
  dp:
    horizon: 16
    n_obs_steps: 2
    n_action_steps: 8
    down_dims:
    - 128
    - 256
    - 512
    kernel_size: 5
    n_groups: 8
    diffusion_step_embed_dim: 128
    pooling: spatial_softmax
    n_keypoints: 32
    backbone_layers: 3
    backbone_norm: group
    backbone_weights: null
    crop_ratio: 0.9
    normalization: limits
    limits_min_range: 0.02
    relative_dims: []
    num_train_timesteps: 100
    num_inference_steps: 10
    scheduler: ddim
    beta_schedule: squaredcos_cap_v2
    beta_start: 0.0001
    beta_end: 0.02
    clip_sample: true
    clip_sample_range: 1.0
    use_ema: true
    ema_power: 0.75
    ema_inv_gamma: 1.0
    ema_min_decay: 0.0
    ema_max_decay: 0.9999
    ema_update_after_step: 0
train:
  epochs: 10
  max_steps: 2000
  seed: null
  batch_size: 32
  accelerator: cpu
  devices: 1
  strategy: auto
  num_nodes: 1
  precision: auto
  deterministic: true
  limit_val_batches: 1.0
  log_every_n_steps: 10
  sanity_val_steps: 2
  checkpoint_every_n_steps: 200
  resume: true
  eval_every_epochs: 2
  eval_episodes: 4
  eval_scenario: standard
  eval_seed_offset: 50000
  end_padding: hold
  recipe:
    act:
      optimizer: adamw
      lr: 0.0001
      lr_backbone: 0.0001
      betas:
      - 0.9
      - 0.999
      eps: 1.0e-08
      weight_decay: 0.0001
      scheduler: cosine
      warmup_steps: 100
      grad_clip: 10.0
    corract:
      optimizer: adamw
      lr: 0.0001
      lr_backbone: 0.0001
      betas:
      - 0.9
      - 0.999
      eps: 1.0e-08
      weight_decay: 0.0001
      scheduler: cosine
      warmup_steps: 100
      grad_clip: 10.0
    dp:
      optimizer: adamw
      lr: 0.0001
      lr_backbone: null
      betas:
      - 0.95
      - 0.999
      eps: 1.0e-08
      weight_decay: 1.0e-06
      scheduler: cosine
      warmup_steps: 100
      grad_clip: 0.0
inference:
  temporal_agg: true
  agg_k: 0.01
  agg_convention: paper
  n_action_steps: 1
eval:
  policies:
  - act
  - corract
  - dp
  scenarios:
  - standard
  - low_light
  - camera_occlusion
  - target_occlusion
  - target_maneuver
  - monte_carlo
  - grayscale
  episodes: 20
  grid_episodes: 1
  max_cells: null
  seed_offset: 100000
  workers: 2
  keep_traces: 3
  videos: 1
  latency_ms: {}
spacecraft:
  base_mass: 300.0
  wheel_torque: 0.1
  joints:
  - joint1
  - joint2
paths:
  episodes_dir: data/episodes
  store: data/episodes.zarr
  pairs: data/pairs.zarr
  models_dir: models
  eval_dir: results/eval
  report_dir: results/report
  bench_dir: results/bench
  mlflow_db: mlflow.db
