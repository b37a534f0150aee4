"""The ``towerbench perf`` benchmark at a tiny size (prints its tables)."""

from __future__ import annotations

import io

import pytest

from towerbench.errors import ConfigError
from towerbench.studies.perf import perf_main


@pytest.mark.bench
def test_perf_tiny_prints_tables():
    out = io.StringIO()
    rc = perf_main(["n=300", "uniform=200", "edges=5", "regions=3,2", "full=true"], out=out)
    text = out.getvalue()
    print(text)
    assert rc == 0
    for title in ("Check cost", "Task-space motion checks", "Agreement", "Scaling"):
        assert title in text
    assert "full tower" in text


def test_perf_rejects_unknown_argument():
    with pytest.raises(ConfigError):
        perf_main(["bogus=1"])
