"""Location of the tables shipped in ``pesph/cooling/data`` (see data/PROVENANCE.md)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def shipped(name: str) -> Path:
    """Path of the shipped data file ``name``."""
    return Path(str(resources.files("pesph.cooling") / "data" / name))
