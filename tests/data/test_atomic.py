"""The one atomic writer (corract/data/atomic.py): a reader never sees a half-written file."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from corract.data.atomic import atomic_file, remove_stale_temps, write_json


def test_error_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "out.json"
    write_json(target, {"v": 1})
    with pytest.raises(RuntimeError), atomic_file(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("killed half way")
    assert target.read_text().strip().endswith("}")
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_keep_suffix_gives_the_temporary_the_target_suffix(tmp_path):
    target = tmp_path / "video.mp4"
    with atomic_file(target, keep_suffix=True) as tmp:
        assert tmp.suffix == ".mp4" and tmp.parent == tmp_path and tmp.name.startswith(".")
        tmp.write_bytes(b"x")
    assert target.read_bytes() == b"x"


def test_leftovers_of_a_dead_process_are_removed_live_ones_kept(tmp_path):
    target = tmp_path / "video.mp4"
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    stale = [tmp_path / f".video.mp4.tmp-{dead}", tmp_path / f".video.mp4.tmp-{dead}.mp4"]
    live = tmp_path / f".video.mp4.tmp-{os.getppid()}.mp4"  # our parent process is alive
    for p in (*stale, live):
        p.write_bytes(b"")
    assert sorted(remove_stale_temps(target)) == sorted(stale)
    assert live.exists()
