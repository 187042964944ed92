"""Reading torch files with weights_only=True, with errors that name the file."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch


def load_weights_only(path: str | os.PathLike, what: str) -> Any:
    """Load `path` with weights_only (no code runs from the file); `what` names it in errors."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: {what} not found")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # zip / unpickling errors have many types
        raise ValueError(
            f"{path}: cannot read {what} as a torch file with weights_only ({err})"
        ) from None
