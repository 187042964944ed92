# The verdict over seeds: the three policies retrained with 3 seeds each at the cpu profile and
# evaluated on every scenario (eval.scenarios). `corract sweep summary <id>` then gives mean, std
# and a 95% interval across the seeds per policy and scenario.
# Note: `seed` also seeds the recorded demonstrations (stage record), so each point records its
# own data set too.
name: seeds
description: act, corract and dp, 3 seeds each, cpu profile, every scenario
profile: cpu
policies: [act, corract, dp]
grid:
  seed: [0, 1, 2]
