"""Where the real evaluation data lives (``../shared/data`` beside the repository, or
``$VEG_SHARED_DATA``). It is never part of the product; code that uses it says clearly when
it is absent."""

from __future__ import annotations

import os
from pathlib import Path

from companion.errors import VegError

REPO = Path(__file__).resolve().parents[2]


def shared_data() -> Path:
    """The evaluation-data folder (it may not exist)."""
    env = os.environ.get("VEG_SHARED_DATA")
    return Path(env) if env else REPO.parent / "shared" / "data"


def require(relative: str) -> Path:
    """A path under :func:`shared_data`, or a VegError saying it is absent and how to point
    Veg at a copy."""
    p = shared_data() / relative
    if not p.exists():
        raise VegError(f"evaluation data {p} is absent (it is not shipped with Veg); give the "
                       "folder on the command line or set VEG_SHARED_DATA to a copy of "
                       "shared/data")
    return p
