# corract's pipeline. Every stage command is a `corract ...` call a user can also run by hand;
# `dvc repro` runs them in order, `dvc repro pairs` stops after the data stages. Every output is
# written under a temporary name and renamed into place, so a killed stage leaves nothing DVC
# would accept. `profile` and the overrides `profiles.<p>.<section>` of the sections a stage reads
# are its parameters (every profile's: DVC cannot tell which one is active, so editing another
# profile's section of the same name reruns the stage too). Every profile lists every section,
# possibly empty. CORRACT_PROFILE in the environment is NOT seen by DVC: change `profile:` in
# params.yaml to switch the pipeline's profile.
#
#   record -> ingest -> pairs -> train@{act,corract,dp} --> evaluate@{policy}-{scenario}
#                       bench (latency per policy) ------^        limits (spacecraft)
#
# The MLflow run of each train stage goes to mlflow.db (not a DVC output: the tracking database is
# shared by every stage and sweep); `corract train init-tracking` runs first so parallel stages
# never race on creating it.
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
      - profiles.smoke.sim
      - profiles.cpu.sim
      - profiles.paper.sim
      - profiles.smoke.data
      - profiles.cpu.data
      - profiles.paper.data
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
      - data.cameras
      - data.pair_gap
      - data.chunk_size
      - data.std_min
      - profile
      - profiles.smoke.data
      - profiles.cpu.data
      - profiles.paper.data
    outs:
      - data/pairs.zarr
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
      # the profile overrides of these sections (every profile: DVC cannot tell which is active)
      - profiles.smoke.train
      - profiles.cpu.train
      - profiles.paper.train
      - profiles.smoke.policy
      - profiles.cpu.policy
      - profiles.paper.policy
      - profiles.smoke.data
      - profiles.cpu.data
      - profiles.paper.data
    outs:
      - models/${item.policy}.ckpt
      # Lightning's last.ckpt, to resume a killed run: persist keeps it across `dvc repro` (DVC
      # does not delete it before the stage runs); not cached (a checkpoint with optimizer
      # state per run would fill the cache). The run resumes only from a checkpoint made with
      # the same configuration (corract/train.py).
      - models/${item.policy}.lightning:
          persist: true
          cache: false
    metrics:
      - models/${item.policy}.json:
          cache: false
  bench:
    # inference latency per policy at the profile's sizes (random weights: latency does not
    # depend on them); evaluate models it (corract/rollout.py)
    cmd: python bench/latency.py --profile ${profile} --out results/bench/latency_${profile}.json
    deps:
      - bench/latency.py
      - corract/policies
      - corract/nn
    params:
      - profile
      - policy
      - data
      - sim.control_hz
      - profiles.smoke.policy
      - profiles.cpu.policy
      - profiles.paper.policy
    outs:
      - results/bench/latency_${profile}.json:
          cache: false
  limits:
    cmd: corract limits --out results/limits.json
    deps:
      - corract/spacecraft.py
      - pipeline/commands/limits.py
      - sim/assets/piper_x.urdf
      - sim/geometry.py
    params:
      - spacecraft
      - sim.masd_limits
    metrics:
      - results/limits.json:
          cache: false
  evaluate:
    matrix:
      policy: ${eval.policies}
      scenario: ${eval.scenarios}
    cmd: >-
      corract eval --policy ${item.policy} --scenario ${item.scenario}
      --out results/eval/${item.policy}-${item.scenario}
    deps:
      - models/${item.policy}.ckpt
      - results/bench/latency_${profile}.json
      - sim
      - corract/rollout.py
      - corract/evaluate.py
      - corract/metrics.py
      - corract/spacecraft.py
      - corract/policies
      - corract/nn
      - corract/config.py
      - corract/data/atomic.py
      - pipeline/commands/eval.py
      - pipeline/tracking.py
    params:
      - eval
      - sim
      - spacecraft
      - data.pair_gap
      - inference
      - profile
      - profiles.smoke.eval
      - profiles.cpu.eval
      - profiles.paper.eval
      - profiles.smoke.sim
      - profiles.cpu.sim
      - profiles.paper.sim
    outs:
      - results/eval/${item.policy}-${item.scenario}/episodes.parquet
      - results/eval/${item.policy}-${item.scenario}/traces
      - results/eval/${item.policy}-${item.scenario}/videos
    metrics:
      - results/eval/${item.policy}-${item.scenario}/metrics.json:
          cache: false
