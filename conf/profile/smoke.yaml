# @package _global_
# smoke: tiny sizes, for tests; the whole pipeline (`python bench/smoke_repro.py`) in about five
# minutes on 2 cores. Its 4-second episodes end before the expert grasps, so the demonstrations
# are kept although they fail: the smoke profile checks plumbing, never competence.
# Overrides conf/config.yaml key by key (a mapping merges, any other value replaces).
profile: smoke

sim: {image_height: 48, image_width: 64, episode_seconds: 4.0}
data: {episodes: 4, keep_failed: true, image_height: 48, image_width: 64, chunk_size: 10,
       loader_workers: 0}
train: {epochs: 1, batch_size: 8, log_every_n_steps: 1, sanity_val_steps: 0}
# one main scenario and one grid (every scenario's env is checked by tests/sim); two cells of the
# grid, its first and last
eval: {episodes: 2, max_cells: 2, scenarios: [standard, monte_carlo]}
policy:
  act: &act_smoke
    {d_model: 32, dim_feedforward: 64, n_heads: 2, n_encoder_layers: 1, n_decoder_layers: 1,
     n_vae_encoder_layers: 1, latent_dim: 8, dropout: 0.0, backbone_layers: 3}
  corract: {<<: *act_smoke, n_cost_blocks: 1}
  dp: {horizon: 8, n_action_steps: 4, down_dims: [32, 64], diffusion_step_embed_dim: 32,
       n_keypoints: 8, backbone_layers: 3, scheduler: ddim, num_inference_steps: 10}
