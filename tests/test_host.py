"""The steal share of the CPU, written beside every training's samples/s."""

from __future__ import annotations

from pathlib import Path

from corract.host import StealMeter, cpu_times


def _stat(path: Path, user: int, system: int, idle: int, steal: int, guest: int = 0) -> None:
    fields = [user, 0, system, idle, 0, 0, 0, steal, guest, 0]
    path.write_text("cpu  " + " ".join(map(str, fields)) + "\ncpu0 1 2 3 4 5 6 7 8 9 10\n")


def test_steal_is_its_share_of_the_cpu_time_since_the_start(tmp_path: Path) -> None:
    stat = tmp_path / "stat"
    _stat(stat, user=100, system=10, idle=50, steal=40)
    meter = StealMeter(stat)
    # +60 user, +0 system, +10 idle, +30 steal; guest (already inside user) is not counted twice
    _stat(stat, user=160, system=10, idle=60, steal=70, guest=20)
    assert meter.fraction() == 0.3


def test_no_proc_stat_gives_none(tmp_path: Path) -> None:
    assert cpu_times(tmp_path / "missing") is None
    assert StealMeter(tmp_path / "missing").fraction() is None
    (tmp_path / "odd").write_text("intr 1 2 3\n")
    assert cpu_times(tmp_path / "odd") is None
