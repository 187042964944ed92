# @package _global_
# cpu: the whole study on a 2-core machine (the default profile).
# Overrides conf/config.yaml key by key (a mapping merges, any other value replaces).
profile: cpu

# 48x64 images, rendered at that size (demonstrations and evaluation see the same pixels; the
# bench renders faster too). At 96x128 a 2-core machine trains too few samples for a competent
# policy within the study's budget: corract after 5 epochs (35k samples) was 0/50 on `standard`.
# Measured on a 2-core Xeon without bf16 hardware (bench/train_throughput.py, fp32, corract,
# samples/s): 96x128 full ResNet-18 6.5; 48x64 ResNet-18 to layer3 13.2 at batch 16, 18.8 at
# batch 32, 19.8 at 64. The fin and the target stay legible at 48x64 (the hand-eye view fills
# with the fin on approach).
sim:
  image_height: 48
  image_width: 64
data:
  image_height: 48
  image_width: 64
  # DART noise while recording, released at the gripper's close (README, "DART noise"). Measured
  # (results/velocity/, corract at this profile, 50 test episodes of `standard`): 11/50 strict
  # successes against 3/50 on clean demonstrations, with the same recipe.
  record_noise: {std: 0.01, tau: 2.0, release_tau: 0.3}
  # The expert takes the fin nearest the tool, not one at random: one mode per start (README,
  # "Which fin the expert takes"). Measured (results/nearest-hold/, corract, 50 test episodes
  # of `standard`): 15/50 strict successes and 30 grasps against 7/50 and 24 with random fins.
  # (train.end_padding hold alone then gave 13/50, no gain; it is set below as part of the
  # hold recipe.)
  expert_feature: nearest
  # 100 demonstrations, not 50 (results/act-demos/, act: grasps 65% -> 82-92% of 50 test episodes,
  # p <= 0.002 at 150), from an expert that halts the held target within 0.25 s of the grasp
  # rather than braking it over 3 s (results/hold-latch/: the learned hold on either data, 37-42/50
  # and 38/50 strict; the halting data make the policy latch 1 s after the grasp instead of 2.5 s).
  episodes: 100
  expert_brake_seconds: 0.25
train:
  # 2,000 optimizer steps (5.2 epochs of the 100 demonstrations' pairs at batch 32), the cosine
  # schedule annealed over them; epochs 10 only bounds it. The results in results/hold-latch/
  # trained 3,448 steps (stop 38: 138 min for the three trainings, over the 90 of issue 6/9);
  # eval/success on the validation episodes was at 1 from step 1,520 (corract) and 2,280 (act).
  # Measured at 2,000 (stop 39, results/steps2000/, fp32 on a host without bf16): act 37/50 and
  # corract 34/50 strict on the 50 test seeds of `standard`, against 37/50 and 40/50 at 3,448
  # (sign tests p = 1 and 0.15).
  epochs: 10
  max_steps: 2000
  # Chunk steps past a demonstration's end train as holding its last action (the demonstration
  # ends at rest; diffusion_policy pads the same way), part of the recipe below.
  end_padding: hold
  batch_size: 32  # 1.4x the samples/s of 16 (per-step overhead of the small transformer)
  # bf16-mixed where the CPU has bf16 hardware (AMX / AVX512_BF16: 1.3x (act) to 1.6x (dp) the
  # samples/s of fp32 on such a 2-core Xeon, README), else 32-true (bf16 is emulated without it:
  # act 3.6 vs 8.7 samples/s).
  precision: auto
  checkpoint_every_n_steps: 200
  eval_every_epochs: 2
  eval_episodes: 4
  # Departures from the reference recipes (tuned for runs of thousands of epochs; 8 epochs here
  # are about 1,750 optimizer steps at batch 32, models/<policy>.json):
  # - act, corract: lr 1e-4, not 1e-5, on all weights: the backbone trains from scratch (ACT's
  #   1e-5 fine-tunes ImageNet weights); cosine to 0 after 100 warm-up steps: a fixed short
  #   budget, annealed (ACT's constant rate suits its runs of thousands of epochs).
  # - act, corract: grad_clip 10 (LeRobot's norm; ACT's code does not clip): a guard for the
  #   10x rate.
  # - dp: warmup_steps 100, not 500 (diffusion_policy's, for runs of hundreds of epochs).
  recipe:
    act: &act_cpu_recipe
      {lr: 1.0e-4, lr_backbone: 1.0e-4, grad_clip: 10.0, scheduler: cosine, warmup_steps: 100}
    corract: *act_cpu_recipe
    dp: {warmup_steps: 100}
policy:
  # ResNet-18 to layer3 (16x down, 256 channels): 3x4 features per camera at 48x64 (as the full
  # ResNet-18 gives at 96x128), 36 visual tokens, 24 cost tokens. One ResNet shared by the three
  # cameras (as ACT's code), d_model 128; the layer counts stay the paper's (4 / 7 / 4, 3 spatial
  # blocks).
  # The hold recipe (README, "The learned hold"; results/hold-latch/, 50 test episodes of
  # `standard` each): act 37/50 and 42/50 strict over two training seeds, corract 40/50, against
  # act's 27/50 and 21/50 with the same recipe but no hold (paired p = 0.021 and 6e-6).
  # - state_effort [6]: the finger force enters the state (the grasp is felt, not only seen);
  # - grip_clock_seconds 3.5: a clock since the finger force first reached grip_onset_force;
  # - motion_weight 1.0: an L1 on the chunk's step-to-step motion (results/act-demos/);
  # - hold_dims: the arm's six joints get the learned hold: a head that predicts the
  #   demonstration has come to rest, after which the policy keeps those joints still.
  act: &act_cpu
    {d_model: 128, dim_feedforward: 512, n_heads: 4, backbone_layers: 3, shared_backbone: true,
     state_effort: [6], grip_clock_seconds: 3.5, motion_weight: 1.0, hold_dims: [0, 1, 2, 3, 4, 5]}
  corract: {<<: *act_cpu}
  # DP samples with DDIM in 10 steps (diffusion_policy's fast variant; DDPM 100 stays
  # available: scheduler ddpm, num_inference_steps 100; the trained network is the same).
  # DDPM 100 took 1.4 s a chunk at 96x128 (14 control periods: every chunk would arrive stale),
  # DDIM 10 0.21 s.
  dp: {down_dims: [128, 256, 512], n_keypoints: 32, backbone_layers: 3, scheduler: ddim,
       num_inference_steps: 10}
