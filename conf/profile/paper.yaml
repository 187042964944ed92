# @package _global_
# paper: the paper's sizes (480x640 images, 15x20x512 features, a 15x20x15x20 cost volume, 600
# cost tokens, 1502 encoder tokens, d_model 512), for one GPU. The policies keep the defaults of
# conf/config.yaml (the papers'); training uses the reference recipes.
profile: paper

sim: {control_hz: 30, image_height: 480, image_width: 640}
data: {episodes: 50, image_height: 480, image_width: 640, chunk_size: 60}
train: {epochs: 100, batch_size: 8, accelerator: auto}
eval: {episodes: 50, grid_episodes: 50}
