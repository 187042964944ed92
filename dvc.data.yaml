# The data stages (record -> ingest -> pairs), for the integrator to merge under `stages:` of
# dvc.yaml. Each command is one a user can also run by hand; every output is written under a
# temporary name and renamed into place, so a killed stage leaves no output DVC would accept.
# `profiles` is a parameter because the chosen profile's overrides change what each stage makes.
stages:
  record:
    cmd: corract data record --out data/episodes
    deps:
      - sim
      - corract/data/record.py
      - corract/data/episode.py
      - corract/data/atomic.py
    params:
      - sim
      - data.train_scenario
      - data.episodes
      - data.keep_failed
      - seed
      - profile
      - profiles
    outs:
      - data/episodes
  ingest:
    cmd: corract data ingest data/episodes --out data/episodes.zarr
    deps:
      - data/episodes
      - corract/data/ingest.py
      - corract/data/episode.py
      - corract/data/zarr_io.py
      - corract/data/atomic.py
    outs:
      - data/episodes.zarr
  pairs:
    cmd: corract data pairs --store data/episodes.zarr --out data/pairs.zarr
    deps:
      - data/episodes.zarr
      - corract/data/pairs.py
      - corract/data/zarr_io.py
      - corract/data/atomic.py
    params:
      - data.image_height
      - data.image_width
      - data.correlation_camera
      - data.pair_gap
      - data.chunk_size
      - data.std_min
      - profile
      - profiles
    outs:
      - data/pairs.zarr
