"""OMPL trials depend on their trial seed only, not on which trials ran before them in the process.

The ``ompl`` wheel seeds its process-wide RNG once (later seeds are ignored), so the trial engine runs each
trial of an ``isolate_trials`` planner in a process forked before any OMPL RNG exists.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

_JOB = textwrap.dedent(
    """
    import json, sys
    from towerbench.experiment.config import RunSpec
    from towerbench.experiment.runner import TrialRunner
    from towerbench.planners.ompl_bridge import _OMPL_STATE

    def run(out, queries):
        spec = RunSpec(planner="ompl_rrt_connect", planner_params={}, region=2, space="task", time_limit=1.0,
                       stop_at_first=False, max_iterations=None, runs=1, seed=3, queries=queries, margin=0.005,
                       query_file=None, record=False, progress=False)
        return {r["query"]: r["joint_path"] for r in TrialRunner(spec, out).run()}

    out = sys.argv[1]
    after_others = run(out + "/a", (0, 2, 1))[1]
    alone = run(out + "/b", (1,))[1]
    print(json.dumps({"after_others": after_others, "alone": alone, "parent_rng": _OMPL_STATE["rng_started"]}))
    """
)


def _run(tmp: Path) -> dict:
    proc = subprocess.run([sys.executable, "-c", _JOB, str(tmp)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_an_ompl_trial_does_not_depend_on_the_trials_before_it(tmp_path: Path) -> None:
    first = _run(tmp_path / "p1")
    assert first["after_others"] is not None
    assert first["after_others"] == first["alone"], "the result of query 1 changed with the trials run before it"
    assert first["parent_rng"] is False, "the parent process must never start OMPL's RNG"
    second = _run(tmp_path / "p2")  # and a fresh process gives the same path again
    assert second["alone"] == first["alone"]


@pytest.mark.bench
def test_bench_fresh_process_overhead() -> None:
    """Prints the fork round trip of :func:`in_fresh_process` with a world built and kernels warm."""
    import statistics
    import time

    from towerbench.experiment.trial import in_fresh_process, warm_up
    from towerbench.world import World

    warm_up()
    world = World(2)
    try:
        times = []
        for _ in range(20):
            t0 = time.perf_counter()
            in_fresh_process(lambda: 1)
            times.append(time.perf_counter() - t0)
    finally:
        world.close()
    print(
        f"\nfresh-process round trip: median {1000 * statistics.median(times):.1f} ms, "
        f"max {1000 * max(times):.1f} ms over 20 (world built, kernels warm)"
    )
