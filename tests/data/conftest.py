"""Shared fixtures: small synthetic episodes written in the real layout."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from corract.data.synthetic import write_synthetic_episodes

LENGTHS = (12, 7, 15, 9)
SRC_HW = (32, 40)  # source frame size of the synthetic episodes


@pytest.fixture
def lengths() -> tuple[int, ...]:
    return LENGTHS


@pytest.fixture
def episodes(tmp_path: Path) -> list[Path]:
    """Four synthetic episodes (lengths LENGTHS, 3 cameras of 32x40, D = 7)."""
    return write_synthetic_episodes(
        tmp_path / "episodes", LENGTHS, seed=3, height=SRC_HW[0], width=SRC_HW[1]
    )


@pytest.fixture
def all_files() -> Callable[[Path], dict[str, bytes]]:
    """Every file under a folder by relative path -> its bytes."""

    def read(root: Path) -> dict[str, bytes]:
        return {
            str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
        }

    return read
