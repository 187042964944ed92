# The part of gap.yaml one sitting affords beside other work: corract with frame-pair gaps 1, 3
# and 5 (I_t paired with I_{t-gap}; the target moves less than a pixel between consecutive frames
# at 64x48), evaluated on `standard` only (20 episodes, seeds 100000-100019, as the pipeline's).
# Gap 1 is the profile's value: the pipeline's corract, seconds when dvc.lock is current. Gaps 3
# and 5 rebuild the pairs and retrain corract (69 min at one thread on the fp32 host of stop 40).
# gap.yaml later restores these trainings from DVC's run cache and only evaluates the other
# scenarios.
name: gap-standard
description: corract with data.pair_gap 1, 3 and 5, cpu profile, standard only
profile: cpu
policies: [corract]
fixed:
  eval.scenarios: [standard]
grid:
  data.pair_gap: [1, 3, 5]
runner: {kind: threads, workers: 1}
