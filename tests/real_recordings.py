"""Where the tests find the real recordings (ROS 2 bags with TF, read in place, never copied
into the repository): the folder ``$SENTINEL_REAL_DATA`` names, else ``shared/data/real``
beside the repository or beside one of its parent folders (a git worktree kept inside
another folder finds the same data). A test that needs one skips when it is not there."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

__all__ = ["ENV", "real_data_dir", "real_recording"]

ENV = "SENTINEL_REAL_DATA"
_REPO = Path(__file__).resolve().parents[1]
_BESIDE = Path("shared") / "data" / "real"


def real_data_dir() -> Path:
    """The folder of the real recordings (it may not exist on this machine)."""
    env = os.environ.get(ENV)
    if env:
        return Path(env)
    for folder in _REPO.parents:
        if (folder / _BESIDE).is_dir():
            return folder / _BESIDE
    return _REPO.parent / _BESIDE


def real_recording(name: str) -> Path:
    """The recording `name` (a folder or file in :func:`real_data_dir`); skips the calling
    test when it is not on this machine."""
    path = real_data_dir() / name
    if not path.exists():
        pytest.skip(f"real recording {path} not present (set {ENV} to its folder)")
    return path
