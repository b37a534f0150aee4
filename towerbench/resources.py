"""Locate packaged data (``conf/`` and ``assets/``) independent of the working directory."""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def assets_dir() -> Path:
    """Directory of the packaged ``assets/`` (installed as ``towerbench.assets``)."""
    return Path(str(resources.files("towerbench.assets")))


def conf_dir() -> Path:
    """Directory of the packaged Hydra configs (installed as ``towerbench.conf``)."""
    return Path(str(resources.files("towerbench.conf")))


def asset_path(*parts: str) -> Path:
    """Path of one packaged asset, e.g. ``asset_path("queries", "region2.json")``."""
    return assets_dir().joinpath(*parts)
