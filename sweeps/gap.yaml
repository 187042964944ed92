# corract with frame-pair gaps 1, 3 and 5 (I_t paired with I_{t-gap}): the pairs are rebuilt,
# corract retrained and evaluated on every scenario for each gap, at the cpu profile.
name: gap
description: corract with data.pair_gap 1, 3 and 5, cpu profile, every scenario
profile: cpu
policies: [corract]
grid:
  data.pair_gap: [1, 3, 5]
