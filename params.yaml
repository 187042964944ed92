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
  masd_limits: {j1: 0.178, j2: 0.255}
  rest_speed: 0.001
  rest_hold_seconds: 1.0
  target_speed_range: [0.006, 0.012]

data:
  train_scenario: standard
  episodes: 50
  workers: 2
  keep_failed: false
  image_height: 96
  image_width: 128
  correlation_camera: global_front
  pair_gap: 1
  chunk_size: 20
  std_min: 0.01
  val_fraction: 0.1
  in_memory: auto
  loader_workers: 1

policy:
  act: {}
  corract: {}
  dp: {}

train:
  epochs: 20
  batch_size: 16
  lr: 1.0e-4
  lr_backbone: 1.0e-5
  weight_decay: 1.0e-4

inference:
  temporal_agg: true
  agg_k: 0.01
  agg_convention: paper

eval:
  episodes: 20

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
    train: {epochs: 1, batch_size: 8}
    eval: {episodes: 2}
  cpu: {}
  paper:
    sim: {control_hz: 30, image_height: 480, image_width: 640}
    data: {episodes: 50, image_height: 480, image_width: 640, chunk_size: 60}
    train: {epochs: 100, batch_size: 8, accelerator: auto, lr: 1.0e-5, lr_backbone: 1.0e-5}
    eval: {episodes: 50}
