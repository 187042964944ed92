"""The grip clock: seconds since the fingers closed on something, from the finger force alone.

The finger force (the last dim of `effort`, N) is about 0 while the gripper is open or closes on
nothing and about -10.7 N once it holds a fin (the cpu profile's demonstrations: 0, then -6 to
-8 at the first frame of contact, then -10.7). A policy that reads qpos, the images and the force
cannot tell how far into the brake after the grasp it is (`results/brake-phase/`): the clock says
it, as a real controller knows when its own gripper closed. One rule serves training (every frame
of a pair cache, `grip_seconds`) and the closed loop (`GripClock`, step by step), so the two
cannot disagree: the clock starts at the first frame of the episode whose |force| reaches
`onset` N and runs on from there (it does not restart if the force drops again); 0 before.

`at_rest` labels the frames after which the demonstration's arm no longer moves: the targets of a
learned hold (`policy.act.hold_dims`), which tells the policy when its motion is over.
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


def at_rest(
    action: np.ndarray, episode_ends: np.ndarray, dims: tuple[int, ...], tol: float
) -> np.ndarray:
    """The hold label of every frame (N,) bool: True where the demonstration's targets on `dims`
    stay within `tol` (rad) of each other from this frame to its episode's end, i.e. the expert
    has finished moving those joints for good.

    Why the rest of the episode and not a window: "done" means the motion does not resume, and
    the label is then monotone within an episode (False ... False, True ... True), which is what a
    latch can follow. The last frame of an episode is always at rest. `action` is (N, A), the
    episodes stored back to back (`episode_ends`: cumulative frame counts).
    """
    if tol < 0:
        raise ValueError(f"at_rest: tol must be >= 0 rad, got {tol}")
    out = np.zeros(len(action), bool)
    start = 0
    for end in np.asarray(episode_ends, np.int64):
        # (n, len(dims)), last frame first, so that accumulating runs over suffixes
        seg = np.asarray(action[start:end][:, list(dims)], np.float64)[::-1]
        hi = np.maximum.accumulate(seg, axis=0)[::-1]  # max over each suffix
        lo = np.minimum.accumulate(seg, axis=0)[::-1]
        out[start:end] = ((hi - lo) <= tol).all(axis=1)
        start = int(end)
    return out
