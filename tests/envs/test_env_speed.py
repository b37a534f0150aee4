"""Env throughput benchmark (``pytest -m bench tests/envs/test_env_speed.py -s``): prints figures, asserts no timing."""

from __future__ import annotations

import numpy as np
import pytest

from towerbench.training.env_speed import format_result, side_by_side, vector_steps_per_s


@pytest.mark.bench
def test_towerarm_vs_pandareach_side_by_side(capsys: pytest.CaptureFixture[str]) -> None:
    res = side_by_side(steps=2000, repeats=5)
    with capsys.disabled():
        print("\n" + format_result(res))
    assert all(np.isfinite(v) and v > 0 for v in res["median"].values())
    if "PandaReach-v3" in res["median"]:
        assert "ratio" in res


@pytest.mark.bench
def test_async_vector_scaling(capsys: pytest.CaptureFixture[str]) -> None:
    rates = {n: vector_steps_per_s("TowerArm-v0", n, 2000) for n in (1, 2)}
    with capsys.disabled():
        print("\n" + ", ".join(f"async {n} workers: {r:.0f} env steps/s" for n, r in rates.items()))
    assert all(r > 0 for r in rates.values())
