# corract parameters. The top level holds the defaults; `profiles:` overrides them per profile.
# Pick a profile here, or per command with CORRACT_PROFILE=smoke|cpu|paper.
#   smoke: tiny, for tests; the whole pipeline in a few minutes on 2 cores.
#   cpu:   the whole study on a 2-core machine (the default).
#   paper: the paper's sizes (480x640 images, 15x20x512 features, 1502 tokens), for one GPU.
profile: cpu
seed: 0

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

data:
  train_scenario: standard
  episodes: 50
  workers: 2
  keep_failed: false
  image_height: 96
  image_width: 128
  correlation_camera: global_front
  cameras: null  # the store's cameras in store order; or a list: those, in that order
  pair_gap: 1
  chunk_size: 20
  std_min: 0.01
  val_fraction: 0.1
  in_memory: auto
  loader_workers: 1

# Policy sizes. Defaults here are the papers' (ACT / this paper / diffusion_policy); the profiles
# below shrink them. Shared facts (chunk size k, image size, cameras) come from `data:`.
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
  corract:
    <<: *act_paper
    n_cost_latents: 2
    n_cost_blocks: 3
    cost_scale: true
    cost_cnn_layers: null  # derived from the feature map (3 at 15x20: -> 7x10 -> 3x5 -> 2x3)
  dp:
    horizon: 16
    n_obs_steps: 2
    n_action_steps: 8
    down_dims: [512, 1024, 2048]
    kernel_size: 5
    diffusion_step_embed_dim: 128
    pooling: spatial_softmax
    num_train_timesteps: 100
    num_inference_steps: 100
    scheduler: ddpm
    use_ema: true
    crop_ratio: 0.9  # random crop at training, centre crop at inference (CropRandomizer)
    normalization: limits  # qpos/action [min, max] -> [-1, 1]; clip_sample clips there
    limits_min_range: 0.02  # floor on max - min (a constant dim maps to 0)

# Training (corract/train.py). Seeded with `seed` (no per-policy offset: every policy sees the
# same split and batch order). Multi-GPU: accelerator gpu, devices N, strategy ddp, under torchrun.
train:
  epochs: 20
  max_steps: -1  # -1: no limit
  batch_size: 16
  accelerator: cpu
  devices: 1
  strategy: auto
  precision: 32-true
  deterministic: true
  # Resume: last.ckpt in models/<policy>.lightning/ (a persistent DVC output), written every
  # checkpoint_every_n_steps optimizer steps (0: at every epoch end) and at the end of the run; a
  # run resumes from it when it was made with the same configuration (not counting epochs and
  # max_steps), else trains from scratch and says why.
  checkpoint_every_n_steps: 0
  resume: true
  # Closed-loop evaluation during training: every eval_every_epochs epochs (0: off) a few
  # episodes of eval_scenario (1 worker, latency 0), logged as eval/success at the step. Off in
  # every profile: each episode costs a full 30 s rollout (not measured per profile yet).
  eval_every_epochs: 0
  eval_episodes: 3
  eval_scenario: standard
  # Optimisation per policy: AdamW, lr (lr_backbone: the backbones' rate, null = lr), betas, eps,
  # weight_decay, scheduler constant | cosine (per step, to 0 at the last step) after
  # warmup_steps of linear warm-up, grad_clip (max norm, 0: off). Defaults: each method's
  # reference recipe (registered with the policy: corract/policies/{act,dp}/config.py). Image
  # augmentation belongs to the policy (policy.dp.crop_ratio): inference crops too.
  recipe:
    act: &act_recipe  # ACT: constant 1e-5 (backbone 1e-5 fine-tunes ImageNet weights), wd 1e-4
      {lr: 1.0e-5, lr_backbone: 1.0e-5, betas: [0.9, 0.999], eps: 1.0e-8, weight_decay: 1.0e-4,
       scheduler: constant, warmup_steps: 0, grad_clip: 0.0}
    corract: *act_recipe  # the paper trains corract as ACT
    dp:  # diffusion_policy: 1e-4 on all weights, cosine after 500 warm-up steps
      {lr: 1.0e-4, lr_backbone: null, betas: [0.95, 0.999], eps: 1.0e-8, weight_decay: 1.0e-6,
       scheduler: cosine, warmup_steps: 500, grad_clip: 0.0}

inference:
  temporal_agg: true
  agg_k: 0.01
  agg_convention: paper

# Closed-loop evaluation (`corract eval`, stage evaluate). Seeds start at seed_offset, apart from
# the demonstrations' seeds. Latency per policy: the bench stage's measurement unless set here.
eval:
  policies: [act, corract, dp]
  scenarios: [standard, low_light, camera_occlusion, target_occlusion, target_maneuver,
              monte_carlo, grayscale]
  episodes: 20  # per policy and main scenario
  grid_episodes: 1  # per cell of monte_carlo / grayscale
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

profiles:
  smoke:
    sim: {image_height: 48, image_width: 64, episode_seconds: 30.0}
    data: {episodes: 4, image_height: 48, image_width: 64, chunk_size: 10, loader_workers: 0}
    train: {epochs: 1, batch_size: 8, log_every_n_steps: 1, sanity_val_steps: 0}
    eval: {episodes: 2}
    policy:
      act: &act_smoke
        {d_model: 32, dim_feedforward: 64, n_heads: 2, n_encoder_layers: 1, n_decoder_layers: 1,
         n_vae_encoder_layers: 1, latent_dim: 8, dropout: 0.0, backbone_layers: 3}
      corract: {<<: *act_smoke, n_cost_blocks: 1}
      dp: {horizon: 8, n_action_steps: 4, down_dims: [32, 64], diffusion_step_embed_dim: 32,
           n_keypoints: 8, backbone_layers: 3, scheduler: ddim, num_inference_steps: 10}
  cpu:
    sim: {}
    data: {}
    # 3 epochs: what 2 cores train in under 2 hours for the three policies (measured times and
    # samples/s: README, Profiles; per run in models/<policy>.json). A checkpoint every 200 steps
    # (a few minutes of training here): a killed run loses at most that.
    train:
      epochs: 5
      precision: bf16-mixed
      checkpoint_every_n_steps: 200
      eval_every_epochs: 1
      eval_episodes: 4
      # Departures from the reference recipes (3 epochs are 1,317 optimizer steps here,
      # models/<policy>.json; the reference recipes are tuned for runs of thousands of epochs):
      # - act, corract: lr 1e-4, not 1e-5: a short run from scratch; 1e-4 is what the measured
      #   cpu runs used. lr_backbone = lr: the backbone trains from scratch (ACT's 1e-5
      #   fine-tunes ImageNet weights); not measured otherwise.
      # - act, corract: grad_clip 10 (LeRobot's norm; ACT's code does not clip): a guard for the
      #   10x rate, as in the measured cpu runs.
      # - dp: warmup_steps 100, not 500: 500 would be 38% of the run (a negligible start of
      #   diffusion_policy's runs); 100 is 8%. Not measured against 500.
      recipe:
        act: &act_cpu_recipe {lr: 1.0e-4, lr_backbone: 1.0e-4, grad_clip: 10.0}
        corract: *act_cpu_recipe
        dp: {warmup_steps: 100}
    eval: {}
    policy:
      # 96x128 images; the full ResNet-18 (32x down, as the paper): 3x4x512 features per camera,
      # 36 visual tokens, 24 cost tokens (cost CNN 3x4 -> 2x3). At batch 1 on 2 cores the time
      # goes to streaming weights, so this profile is sized for the 100 ms control period
      # (bench/latency.py --profile cpu): one ResNet-18 shared by the three cameras (as ACT's
      # code), d_model 128. The layer counts stay the paper's (4 / 7 / 4, 3 spatial blocks).
      act: &act_cpu
        {d_model: 128, dim_feedforward: 512, n_heads: 4, backbone_layers: 4, shared_backbone: true}
      corract: {<<: *act_cpu}
      # DP samples with DDIM in 10 steps (diffusion_policy's fast variant; DDPM 100 stays
      # available: scheduler ddpm, num_inference_steps 100; the trained network is the same).
      # One chunk at batch 1, 1 thread, this 2-core machine busy with a training job: DDPM 100
      # 1.4 s (14 control periods at 10 Hz, more than the 8 actions a chunk runs: every chunk
      # would arrive stale), DDIM 10 0.21 s (3 periods, 5 of its 8 actions still ahead).
      dp: {down_dims: [128, 256, 512], n_keypoints: 32, backbone_layers: 4, scheduler: ddim,
           num_inference_steps: 10}
  paper:
    sim: {control_hz: 30, image_height: 480, image_width: 640}
    data: {episodes: 50, image_height: 480, image_width: 640, chunk_size: 60}
    train: {epochs: 100, batch_size: 8, accelerator: auto}  # the reference recipes
    policy: {}
    eval: {episodes: 50, grid_episodes: 50}
