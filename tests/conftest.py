"""Shared fixtures: the toy plugin distribution (``toy_plugin.py``) on a temporary path."""

from __future__ import annotations

from pathlib import Path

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
