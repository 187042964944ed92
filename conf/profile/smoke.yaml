# @package _global_
# smoke: tiny sizes, for tests; the whole pipeline in a few minutes on 2 cores.
# Overrides conf/config.yaml key by key (a mapping merges, any other value replaces).
profile: smoke

sim: {image_height: 48, image_width: 64, episode_seconds: 30.0}
data: {episodes: 4, image_height: 48, image_width: 64, chunk_size: 10, loader_workers: 0}
train: {epochs: 1, batch_size: 8, log_every_n_steps: 1, sanity_val_steps: 0}
eval: {episodes: 2, max_cells: 2}  # two cells of each grid: its first and last
policy:
  act: &act_smoke
    {d_model: 32, dim_feedforward: 64, n_heads: 2, n_encoder_layers: 1, n_decoder_layers: 1,
     n_vae_encoder_layers: 1, latent_dim: 8, dropout: 0.0, backbone_layers: 3}
  corract: {<<: *act_smoke, n_cost_blocks: 1}
  dp: {horizon: 8, n_action_steps: 4, down_dims: [32, 64], diffusion_step_embed_dim: 32,
       n_keypoints: 8, backbone_layers: 3, scheduler: ddim, num_inference_steps: 10}
