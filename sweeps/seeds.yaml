# The verdict over seeds: the three policies retrained with 3 seeds each at the cpu profile and
# evaluated on every scenario (eval.scenarios). `corract sweep summary <id>` then gives mean, std
# and a 95% interval across the seeds per policy and scenario.
# `train.seed` seeds the training only (initial weights, noise, batch order): every point trains
# on the same demonstrations and split (the top-level `seed`), so the spread is the training's.
# The first point is null, the profile's own value (train with the top-level seed, 0): its
# params are the pipeline's, so when dvc.lock is current (`make repro`) DVC finds every stage
# unchanged and that point costs seconds, not a study; a literal 0 would train the same weights
# again under another parameter value.
name: seeds
description: act, corract and dp, 3 seeds each, cpu profile, every scenario
profile: cpu
policies: [act, corract, dp]
grid:
  train.seed: [null, 1, 2]
