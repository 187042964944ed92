"""How much of this machine's CPU the hypervisor took: the steal share, for speed figures.

On a shared virtual machine the host may run other guests on "our" cores; Linux counts that time
as `steal` in /proc/stat. A training's samples/s or an evaluation's episodes/s then fall for no
reason in the code (measured here: 27-37% steal during a training whose rate halved), so every
speed figure is written with the steal share over the same interval.
"""

from __future__ import annotations

from pathlib import Path

PROC_STAT = Path("/proc/stat")
STEAL_FIELD = 7  # user nice system idle iowait irq softirq steal guest guest_nice


def cpu_times(stat: Path = PROC_STAT) -> list[int] | None:
    """The aggregate `cpu` line of /proc/stat in clock ticks, or None where there is none."""
    try:
        first = stat.read_text().splitlines()[0].split()
    except (OSError, IndexError):
        return None
    if not first or first[0] != "cpu" or len(first) <= STEAL_FIELD + 1:
        return None
    return [int(x) for x in first[1:]]


class StealMeter:
    """Steal share of all CPU time from construction to `fraction()` (None: not Linux)."""

    def __init__(self, stat: Path = PROC_STAT) -> None:
        self.stat = stat
        self.start = cpu_times(stat)

    def fraction(self) -> float | None:
        end = cpu_times(self.stat)
        if self.start is None or end is None:
            return None
        delta = [b - a for a, b in zip(self.start, end, strict=False)]
        # guest time is already counted in user: leave guest and guest_nice out of the total
        total = sum(delta[: STEAL_FIELD + 1])
        return delta[STEAL_FIELD] / total if total > 0 else 0.0
