"""The shared/ folder (reference meshes, the paper): beside the checkout, or where $HAPTICLI_SHARED says.

CI has it, so a test that needs one of its files fails when the file is missing instead of skipping.
"""

from __future__ import annotations

import os
from pathlib import Path

SHARED_ENV = "HAPTICLI_SHARED"  # overrides where the shared/ folder (meshes/ inside) is


def shared_dir() -> Path:
    """$HAPTICLI_SHARED, else the shared/ folder beside this checkout."""
    override = os.environ.get(SHARED_ENV)
    return Path(override) if override else Path(__file__).resolve().parents[3] / "shared"


def shared_mesh(name: str) -> Path:
    """The path of shared/meshes/`name`; FileNotFoundError naming where it was looked for."""
    path = shared_dir() / "meshes" / name
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: shared/ belongs beside the checkout (or set {SHARED_ENV})")
    return path
