# The verdict over seeds: the three policies retrained with 3 seeds each at the cpu profile and
# evaluated on every scenario (eval.scenarios). `corract sweep summary <id>` then gives mean, std
# and a 95% interval across the seeds per policy and scenario; the report's C1 uses it.
# `train.seed` seeds the training only (initial weights, noise, batch order): every point trains
# on the same demonstrations and split (the top-level `seed`), so the spread is the training's.
# The null seed is the profile's own value (train with the top-level seed, 0): its params are the
# pipeline's, so when dvc.lock is current (`make repro`) DVC finds its stages unchanged and that
# point costs seconds, not a study; a literal 0 would train the same weights again under another
# parameter value.
# One policy per point (eval.policies, targets evaluate: only that policy's train and evaluate
# stages), so the sweep ends point by point and a sitting keeps what it finished: the manifest is
# rewritten as each point ends, and a training that ended before a stop is restored from DVC's
# run cache by the next run. On the 2-core fp32 host of stops 39-42: act 53-55 min and corract
# 69 min of training at one thread beside another point; dp 42-51 min on both cores, one point
# at a time (two dp trainings side by side at one thread each ran at half that throughput, stop
# 42: hence workers 1); every scenario is 35-38 min of episodes for act or corract and about
# 12 min for dp (its episodes end early), 145 episodes per policy.
name: seeds
description: act, corract and dp, 3 training seeds each, one policy per point, cpu profile, every scenario
profile: cpu
targets: [evaluate]
grid:
  eval.policies: [[act], [corract], [dp]]
  train.seed: [null, 1, 2]
runner: {kind: threads, workers: 1}
