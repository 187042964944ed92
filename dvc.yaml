# corract's pipeline. Every stage command is a `corract ...` call a user can also run by hand;
# `dvc repro` runs them in order, `dvc repro pairs` stops after the data stages. Every output is
# written under a temporary name and renamed into place, so a killed stage leaves nothing DVC
# would accept. Every command reads ./params.yaml and resolves every path against the working
# directory, so `dvc exp run --temp` / `--queue` copies read and write their own files.
#
# Parameters: params.yaml is the resolved composition of conf/ (Hydra; `corract params use
# PROFILE`, or `dvc exp run -S profile=P -S key=value`, hydra being enabled in .dvc/config). A
# stage's `params:` are the keys its command reads that can change its outputs; read but left
# out, as they change speed or where tracking goes, not results: data.workers (record: an
# episode does not depend on the worker that runs it), eval.workers (evaluate: rows do not depend
# on the worker count, tested), paths.mlflow_db (train), inference (train: the weights do not
# depend on it; the policy file stores it, but evaluate applies params' own). Stage commands pass their paths
# explicitly, so `paths.*` are not parameters (but evaluate's latency file, found under
# paths.bench_dir). A stage's `deps:` cover every project module its command imports
# (tests/test_dvc_stages.py checks this).
#
#   record -> ingest -> pairs -> train@{act,corract,dp} --> evaluate@{policy}-{scenario}
#                       bench (latency per policy) ------^        limits (spacecraft)
#
# The MLflow run of each train stage goes to mlflow.db in the working directory (not a DVC
# output: the tracking database is shared by every stage and sweep; a `--temp` / `--queue` copy
# writes its own, removed with the copy, unless MLFLOW_TRACKING_URI points at one database);
# `corract train init-tracking` runs first so parallel stages never race on creating it.
stages:
  record:
    cmd: corract data record --out data/episodes
    deps:
      - sim
      - corract/__init__.py
      - corract/config.py
      - corract/compose.py
      - corract/schema.py
      - corract/spacecraft.py
      - corract/data/__init__.py
      - corract/data/atomic.py
      - corract/data/episode.py
      - corract/data/ingest.py
      - corract/data/lerobot.py
      - corract/data/video_read.py
      - corract/data/pairs.py
      - corract/data/zarr_io.py
      - corract/data/record.py
      - pipeline/__init__.py
      - pipeline/commands/__init__.py
      - pipeline/commands/data.py
    params:
      - sim
      - data.train_scenario
      - data.episodes
      - data.keep_failed
      - data.record_noise
      - data.expert_feature
      - data.expert_brake_seconds
      - data.record_hold_seconds
      - seed
    outs:
      - data/episodes
  ingest:
    cmd: corract data ingest data/episodes --out data/episodes.zarr
    deps:
      - data/episodes
      - corract/__init__.py
      - corract/config.py
      - corract/compose.py
      - corract/schema.py
      - corract/spacecraft.py
      - corract/data/__init__.py
      - corract/data/atomic.py
      - corract/data/episode.py
      - corract/data/ingest.py
      - corract/data/lerobot.py
      - corract/data/video_read.py
      - corract/data/pairs.py
      - corract/data/zarr_io.py
      - sim/__init__.py
      - sim/config.py
      - pipeline/__init__.py
      - pipeline/commands/__init__.py
      - pipeline/commands/data.py
    outs:
      - data/episodes.zarr
  pairs:
    cmd: corract data pairs --store data/episodes.zarr --out data/pairs.zarr
    deps:
      - data/episodes.zarr
      - corract/__init__.py
      - corract/config.py
      - corract/compose.py
      - corract/schema.py
      - corract/spacecraft.py
      - corract/data/__init__.py
      - corract/data/atomic.py
      - corract/data/episode.py
      - corract/data/ingest.py
      - corract/data/lerobot.py
      - corract/data/video_read.py
      - corract/data/pairs.py
      - corract/data/zarr_io.py
      - sim/__init__.py
      - sim/config.py
      - pipeline/__init__.py
      - pipeline/commands/__init__.py
      - pipeline/commands/data.py
    params:
      - data.image_height
      - data.image_width
      - data.correlation_camera
      - data.cameras
      - data.pair_gap
      - data.chunk_size
      - data.std_min
    outs:
      - data/pairs.zarr
  train:
    matrix:
      policy: [act, corract, dp]
    cmd: >-
      corract train init-tracking &&
      corract train run --policy ${item.policy} --pairs data/pairs.zarr
      --out models/${item.policy}.ckpt
    deps:
      - data/pairs.zarr
      - corract/__init__.py
      - corract/config.py
      - corract/compose.py
      - corract/schema.py
      - corract/spacecraft.py
      - corract/callbacks.py
      - corract/evaluate.py
      - corract/metrics.py
      - corract/host.py
      - corract/resume.py
      - corract/rollout.py
      - corract/torchio.py
      - corract/train.py
      - corract/data/__init__.py
      - corract/data/atomic.py
      - corract/data/episode.py
      - corract/data/ingest.py
      - corract/data/lerobot.py
      - corract/data/video_read.py
      - corract/data/pairs.py
      - corract/data/zarr_io.py
      - corract/data/dataset.py
      - corract/data/frames.py
      - corract/data/grip.py
      - corract/nn
      - corract/policies
      - sim
      - pipeline/__init__.py
      - pipeline/commands/__init__.py
      - pipeline/commands/train.py
      - pipeline/tracking.py
    params:
      - train
      - policy.${item.policy}
      - seed
      - profile
      - data.val_fraction
      - data.loader_workers
      - data.in_memory
      - data.in_memory_max_gb
      # the closed-loop evaluation during training (train.eval_every_epochs)
      - data.pair_gap
      - sim
      - spacecraft
      - eval.seed_offset
    outs:
      - models/${item.policy}.ckpt
      # Lightning's last.ckpt (models/<policy>.lightning/, to resume a killed run) is no output:
      # DVC leaves an undeclared file alone, so it survives `dvc repro` as `persist` would, and a
      # persisted output would turn DVC's run cache off for this stage (dvc.stage.cache), so
      # every sweep point retrained its policies even where a point with the same training had
      # run. The run resumes only from a checkpoint made with the same configuration
      # (corract/resume.py).
    metrics:
      - models/${item.policy}.json:
          cache: false
  bench:
    # inference latency per policy at the profile's sizes (random weights: latency does not
    # depend on them); evaluate models it (corract/rollout.py)
    cmd: python bench/latency.py --params params.yaml --out results/bench/latency_${profile}.json
    deps:
      - bench/latency.py
      - corract/__init__.py
      - corract/config.py
      - corract/compose.py
      - corract/schema.py
      - corract/spacecraft.py
      - corract/torchio.py
      - corract/data/__init__.py
      - corract/data/atomic.py
      - corract/data/episode.py
      - corract/data/ingest.py
      - corract/data/lerobot.py
      - corract/data/video_read.py
      - corract/data/pairs.py
      - corract/data/zarr_io.py
      - corract/nn
      - corract/policies
      - sim/__init__.py
      - sim/config.py
    params:
      - profile
      - policy
      - inference
      - data.image_height
      - data.image_width
      - data.chunk_size
      - data.correlation_camera
      - sim.cameras
      - sim.control_hz
    outs:
      - results/bench/latency_${profile}.json:
          cache: false
  limits:
    cmd: corract limits --out results/limits.json
    deps:
      - corract/__init__.py
      - corract/config.py
      - corract/compose.py
      - corract/schema.py
      - corract/spacecraft.py
      - corract/data/__init__.py
      - corract/data/atomic.py
      - corract/data/episode.py
      - corract/data/ingest.py
      - corract/data/lerobot.py
      - corract/data/video_read.py
      - corract/data/pairs.py
      - corract/data/zarr_io.py
      - sim/__init__.py
      - sim/config.py
      - sim/piper.py
      - sim/assets
      - pipeline/__init__.py
      - pipeline/commands/__init__.py
      - pipeline/commands/limits.py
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
      corract eval --policy ${item.policy} --checkpoint models/${item.policy}.ckpt
      --scenario ${item.scenario} --out results/eval/${item.policy}-${item.scenario}
    deps:
      - models/${item.policy}.ckpt
      - results/bench/latency_${profile}.json
      - corract/__init__.py
      - corract/config.py
      - corract/compose.py
      - corract/schema.py
      - corract/spacecraft.py
      - corract/evaluate.py
      - corract/metrics.py
      - corract/rollout.py
      - corract/torchio.py
      - corract/data/__init__.py
      - corract/data/atomic.py
      - corract/data/episode.py
      - corract/data/grip.py
      - corract/data/ingest.py
      - corract/data/lerobot.py
      - corract/data/video_read.py
      - corract/data/pairs.py
      - corract/data/record.py
      - corract/data/zarr_io.py
      - corract/nn
      - corract/policies
      - sim
      - pipeline/__init__.py
      - pipeline/commands/__init__.py
      - pipeline/commands/eval.py
      - pipeline/tracking.py
      # --runner dask|processes|ray (episodes as Prefect tasks); not the sweep flow's modules,
      # so editing a sweep reruns no evaluation
      - corract/runner.py
      - pipeline/task_runners.py
      - pipeline/evaluate_flow.py
    params:
      - profile
      - eval.episodes
      - eval.grid_episodes
      - eval.max_cells
      - eval.seed_offset
      - eval.latency_ms
      - eval.keep_traces
      - eval.videos
      - paths.bench_dir
      - sim
      - spacecraft
      - data.pair_gap
      # the evaluated expert (`--policy expert`) records the demonstrations with these
      - data.expert_feature
      - data.expert_brake_seconds
      # how chunks are executed: applied here, not baked into the policy file, so changing
      # them re-runs the evaluation only
      - inference
    outs:
      - results/eval/${item.policy}-${item.scenario}/episodes.parquet
      - results/eval/${item.policy}-${item.scenario}/traces
      - results/eval/${item.policy}-${item.scenario}/videos
    metrics:
      - results/eval/${item.policy}-${item.scenario}/metrics.json:
          cache: false
  report:
    # tables, figures and C1-C6 verdicts from whichever evaluations exist (corract/report)
    cmd: >-
      corract report --eval-dir results/eval --out results/report --limits results/limits.json
      --sweeps results/sweeps
    deps:
      - results/eval
      - results/limits.json
      # the sweeps' manifests: a seeds sweep's spread across training seeds feeds C1
      - results/sweeps
      - corract  # the report reads policies' files and scenarios' grids: cheap to rerun
      - sim
      - pipeline/__init__.py
      - pipeline/commands/__init__.py
      - pipeline/commands/report.py
      - pipeline/flows.py
      - pipeline/manifest.py
      - pipeline/task_runners.py
      - pipeline/tracking.py
    params:
      - profile
      - sim.masd_limits
      - spacecraft.wheel_torque
      - eval.policies
      - eval.scenarios
    outs:
      - results/report/REPORT.md:
          cache: false
      - results/report/success.md:
          cache: false
      - results/report/success.csv:
          cache: false
      - results/report/oscillation.md:
          cache: false
      - results/report/oscillation.csv:
          cache: false
      - results/report/claims.json:
          cache: false
      - results/report/figures:
          cache: false
    metrics:
      - results/report/summary.json:
          cache: false
    plots:
      - results/report/plots:
          cache: false

plots:
  - results/report/plots/success.csv:
      template: bar_horizontal
      x: strict_pct
      y: label
      title: strict success (%)
  - results/report/plots/oscillation.csv:
      template: bar_horizontal
      x: masd_mean
      y: label
      title: MASD, mean over joints (rad/s^2)
  - eval/success during training:
      x: step
      y:
        results/report/plots/learning/eval_success_act.csv: eval_success
        results/report/plots/learning/eval_success_corract.csv: eval_success
        results/report/plots/learning/eval_success_dp.csv: eval_success
  - validation loss:
      x: step
      y:
        results/report/plots/learning/val_loss_act.csv: val_loss
        results/report/plots/learning/val_loss_corract.csv: val_loss
        results/report/plots/learning/val_loss_dp.csv: val_loss
