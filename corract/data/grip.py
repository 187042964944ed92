"""The grip clock: seconds since the fingers closed on something, from the finger force alone.

The finger force (the last dim of `effort`, N) is about 0 while the gripper is open or closes on
nothing and about -10.7 N once it holds a fin (the cpu profile's demonstrations: 0, then -6 to
-8 at the first frame of contact, then -10.7). A policy that reads qpos, the images and the force
cannot tell how far into the brake after the grasp it is (`results/brake-phase/`): the clock says
it, as a real controller knows when its own gripper closed. One rule serves training (every frame
of a pair cache, `grip_seconds`) and the closed loop (`GripClock`, step by step), so the two
cannot disagree: the clock starts at the first frame of the episode whose |force| reaches
`onset` N and runs on from there (it does not restart if the force drops again); 0 before.
"""

from __future__ import annotations

import numpy as np


class GripClock:
    """Step-by-step grip clock of one episode: `update(force)` once per frame, in order."""

    def __init__(self, onset: float, fps: float) -> None:
        if onset <= 0 or fps <= 0:
            raise ValueError(f"GripClock: onset ({onset} N) and fps ({fps}) must be positive")
        self.onset, self.fps = float(onset), float(fps)
        self.reset()

    def reset(self) -> None:
        self.frame, self.first = 0, None

    def update(self, force: float) -> float:
        """This frame's clock (s), given its finger force (N)."""
        if self.first is None and abs(float(force)) >= self.onset:
            self.first = self.frame
        seconds = 0.0 if self.first is None else (self.frame - self.first) / self.fps
        self.frame += 1
        return seconds


def grip_seconds(
    force: np.ndarray, episode_ends: np.ndarray, onset: float, fps: float
) -> np.ndarray:
    """The clock of every frame (N,) float32 of episodes stored back to back (`episode_ends`:
    cumulative frame counts), from their finger forces (N,)."""
    out = np.zeros(len(force), np.float32)
    clock = GripClock(onset, fps)
    start = 0
    for end in np.asarray(episode_ends, np.int64):
        clock.reset()
        for i in range(start, int(end)):
            out[i] = clock.update(force[i])
        start = int(end)
    return out
