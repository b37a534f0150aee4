"""Shared fixtures: the toy plugin distribution (``toy_plugin.py``) on a temporary path, region 1's world."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from toy_plugin import write_plugin


@pytest.fixture(scope="module")
def plugin_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A directory holding the toy plugin (for ``PYTHONPATH`` of a subprocess)."""
    return write_plugin(tmp_path_factory.mktemp("plugin"))


@pytest.fixture
def in_process_plugin(plugin_dir: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The toy plugin importable (and its entry points visible) in this process."""
    monkeypatch.syspath_prepend(str(plugin_dir))
    return plugin_dir


@pytest.fixture(scope="module")
def world1() -> Iterator[Any]:
    """Region 1's world, one per test module (closed after it)."""
    from towerbench.world import World

    w = World(1)
    yield w
    w.close()
