# @package _global_
# cpu: the whole study on a 2-core machine (the default profile).
# Overrides conf/config.yaml key by key (a mapping merges, any other value replaces).
profile: cpu

# 5 epochs (2,195 optimizer steps at batch 16) in bf16-mixed: on this machine's AMX/AVX-512 bf16
# a training step is 1.6x faster than fp32 (bench/train_throughput.py --precision, idle machine,
# samples/s: act 19.6 -> 31.0, corract 13.8 -> 21.7; dp 19.0 in bf16); the loss falls no worse
# (corract val_loss after 3 epochs: 0.079 in bf16, 0.088 in the previous fp32 3-epoch run). A checkpoint every 200 steps (a few
# minutes of training here): a killed run loses at most that. Closed-loop success
# (eval/success) every epoch over 4 episodes (about a minute per policy and epoch).
train:
  epochs: 5
  precision: bf16-mixed
  checkpoint_every_n_steps: 200
  eval_every_epochs: 1
  eval_episodes: 4
  # Departures from the reference recipes (5 epochs are 2,195 optimizer steps here,
  # models/<policy>.json; the reference recipes are tuned for runs of thousands of epochs):
  # - act, corract: lr 1e-4, not 1e-5: a short run from scratch; 1e-4 is what the measured
  #   cpu runs used. lr_backbone = lr: the backbone trains from scratch (ACT's 1e-5
  #   fine-tunes ImageNet weights); not measured otherwise.
  # - act, corract: grad_clip 10 (LeRobot's norm; ACT's code does not clip): a guard for the
  #   10x rate, as in the measured cpu runs.
  # - dp: warmup_steps 100, not 500: 500 would be 23% of the run (a negligible start of
  #   diffusion_policy's runs); 100 is 5%. Not measured against 500.
  recipe:
    act: &act_cpu_recipe {lr: 1.0e-4, lr_backbone: 1.0e-4, grad_clip: 10.0}
    corract: *act_cpu_recipe
    dp: {warmup_steps: 100}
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
