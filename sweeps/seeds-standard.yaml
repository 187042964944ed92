# The part of seeds.yaml one 3-h sitting on 2 cores affords: act and corract retrained with
# 3 seeds each at the cpu profile and evaluated on `standard` only (20 episodes, seeds
# 100000-100019, as the pipeline's). Per point on the 2-core fp32 host of stop 39: act 46 min
# and corract 73 min of training at one intra-op thread, then 40 episodes; two points at a
# time (`--workers 2`). seeds.yaml (all three policies, every scenario) is about 2.5x this.
# train.seed null is the profile's own value (the pipeline's models: seconds when dvc.lock is
# current), as in seeds.yaml. `corract sweep summary <id>`: mean, std, 95% interval per policy.
name: seeds-standard
description: act and corract, 3 training seeds each, cpu profile, standard only
profile: cpu
policies: [act, corract]
fixed:
  eval.scenarios: [standard]
grid:
  train.seed: [null, 1, 2]
runner: {kind: threads, workers: 2}
