# The verdict over seeds: the three policies retrained with 3 seeds each at the cpu profile and
# evaluated on every scenario (eval.scenarios). `corract sweep summary <id>` then gives mean, std
# and a 95% interval across the seeds per policy and scenario.
# `train.seed` seeds the training only (initial weights, noise, batch order): every point trains
# on the same demonstrations and split (the top-level `seed`), so the spread is the training's.
name: seeds
description: act, corract and dp, 3 seeds each, cpu profile, every scenario
profile: cpu
policies: [act, corract, dp]
grid:
  train.seed: [0, 1, 2]
