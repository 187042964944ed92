# Two points at the smoke profile: the tests run this grid end to end (on a tiny DVC project;
# against this repository each point is the whole smoke pipeline, minutes on 2 cores).
name: smoke
description: two training seeds at the smoke profile (tests)
profile: smoke
grid:
  seed: [0, 1]
