# The `train` stage, for the integrator to merge under `stages:` of dvc.yaml.
# One stage per policy (DVC names them train@act, train@corract, train@dp). The MLflow run goes
# to mlflow.db (not a DVC output: the tracking database is shared by every stage and sweep);
# `corract train init-tracking` runs first so parallel stages never race on creating it.
stages:
  train:
    matrix:
      policy: [act, corract, dp]
    cmd: corract train init-tracking && corract train run --policy ${item.policy}
    deps:
      - corract/train.py
      - corract/config.py
      - corract/policies
      - corract/nn
      - corract/data/dataset.py
      - corract/data/pairs.py
      - corract/data/zarr_io.py
      - pipeline/tracking.py
      - pipeline/commands/train.py
      - data/pairs.zarr
    params:
      - train
      - policy.${item.policy}
      - data
      - profile
      - seed
      # the profile overrides live here: a changed profile section changes what is trained
      - profiles
    outs:
      - models/${item.policy}.ckpt
    metrics:
      - models/${item.policy}.json:
          cache: false
