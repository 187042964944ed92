"""Write outputs atomically: build them under a temporary name beside the target, then rename.

A stage killed part way (kill -9) leaves only a hidden `.<name>.tmp-<pid>` folder, which no reader
accepts (readers open the target name and check its format attributes, which are written last);
the next run of the same stage removes such leftovers when their process is gone.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any


def _temp_prefix(target: Path) -> str:
    return f".{target.name}.tmp-"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_temps(target: Path) -> list[Path]:
    """Remove temporaries of `target` left by runs whose process no longer exists."""
    removed = []
    prefix = _temp_prefix(target)
    if not target.parent.is_dir():
        return removed
    for p in target.parent.iterdir():
        if not p.name.startswith(prefix):
            continue
        pid = re.match(r"\d*", p.name[len(prefix) :]).group()  # tmp-<pid>[-old][.suffix]
        if pid and _pid_alive(int(pid)) and int(pid) != os.getpid():
            continue
        shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
        removed.append(p)
    return removed


@contextlib.contextmanager
def atomic_dir(target: str | os.PathLike) -> Iterator[Path]:
    """Yield an empty temporary directory; on success it replaces `target`, on error it is removed.

    An existing `target` is moved aside first and deleted only once the new one is in place.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temps(target)
    tmp = target.with_name(f"{_temp_prefix(target)}{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = target.with_name(f"{_temp_prefix(target)}{os.getpid()}-old")
    if target.exists() or target.is_symlink():
        shutil.rmtree(old, ignore_errors=True)
        os.replace(target, old)
    os.replace(tmp, target)
    if old.exists():
        shutil.rmtree(old, ignore_errors=True) if old.is_dir() else old.unlink()


@contextlib.contextmanager
def atomic_file(target: str | os.PathLike, keep_suffix: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside `target`; on success it replaces `target`, on error it is
    removed (so a reader never sees a half-written file).

    keep_suffix: the temporary name ends in the target's suffix (for writers that pick a format
    by extension, such as ffmpeg).
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temps(target)
    suffix = target.suffix if keep_suffix else ""
    tmp = target.with_name(f"{_temp_prefix(target)}{os.getpid()}{suffix}")
    try:
        yield tmp
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)


def write_text(target: str | os.PathLike, text: str) -> Path:
    """Write `text` to `target` atomically (`atomic_file`)."""
    with atomic_file(target) as tmp:
        tmp.write_text(text)
    return Path(target)


def write_json(target: str | os.PathLike, data: Any, sort_keys: bool = False) -> Path:
    """Write `data` as indented JSON to `target` atomically (`atomic_file`)."""
    import json

    return write_text(target, json.dumps(data, indent=2, sort_keys=sort_keys) + "\n")
