"""Sweeps on a cluster: Ray (a real two-node cluster on localhost) and submitit, against the joblib launcher.

The Ray cluster is Ray's own test cluster (:class:`ray.cluster_utils.Cluster`): a head and a worker node, one
CPU each, on 127.0.0.1, in a private temp dir, stopped by its own handles (nothing else on the machine is
touched). The sweeps run through the installed console script, as a user runs them, and join the cluster
with ``hydra.launcher.ray.init.address=auto`` (``RAY_ADDRESS``). A Hydra callback (the documented
``hydra.callbacks`` hook, run inside each job) writes the Ray node and pid of every job into its dir.

Planners compared with joblib: ``a_star`` (deterministic), ``bbirrt`` and ``rrt_star_connect`` with
``stop_at_first=true`` (seeded per trial, and they stop at their first solution, so the path does not depend
on how many iterations fit in the budget): same seeds give the same joint paths in any process.
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import os
import secrets
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("ray") is None or importlib.util.find_spec("hydra_plugins.hydra_ray_launcher") is None,
    reason="needs the [cluster] extra (ray, hydra-ray-launcher)",
)
needs_submitit = pytest.mark.skipif(
    importlib.util.find_spec("hydra_plugins.hydra_submitit_launcher") is None,
    reason="needs the [cluster] extra (hydra-submitit-launcher)",
)

PLANNERS = "a_star,bbirrt,rrt_star_connect"
REGIONS = "1,2,3"
FAST = ["queries=[0]", "runs=1", "time_limit=0.5", "stop_at_first=true", "record=false", "progress=false"]
RAY = ["hydra/launcher=ray", "hydra.launcher.ray.init.address=auto"]
PER_JOB = 9  # trials per job in the kill test: 3 queries × 3 runs

CALLBACK = '''
import json, os
from pathlib import Path

from hydra.experimental.callback import Callback


class RayNode(Callback):
    """Write the Ray node id and pid of the job into its output dir (runs inside the job's worker)."""

    def on_job_start(self, config, **kwargs):
        import ray

        out = Path(config.hydra.runtime.output_dir)
        out.mkdir(parents=True, exist_ok=True)
        info = {"node_id": ray.get_runtime_context().get_node_id(), "pid": os.getpid()}
        (out / "ray_node.json").write_text(json.dumps(info))
'''
NODE_CALLBACK = "+hydra.callbacks.ray_node._target_=tb_ray_node.RayNode"


@pytest.fixture(scope="module")
def callback_dir() -> Iterator[Path]:
    d = Path(tempfile.mkdtemp(prefix="tbcb"))
    (d / "tb_ray_node.py").write_text(CALLBACK)
    yield d
    shutil.rmtree(d, ignore_errors=True)


def ray_env(tmp: Path) -> dict[str, str]:
    """Environment for a private Ray under ``tmp``: its own temp dir and token, loopback only, no usage stats.

    ``RAY_TMPDIR`` keeps sockets, logs and ``ray_current_cluster`` away from any other Ray on the machine;
    the token file replaces the user's ``~/.ray/auth_token``.
    """
    (tmp / "ray").mkdir(exist_ok=True)
    token = tmp / "auth_token"
    if not token.exists():
        token.write_text(secrets.token_hex(32))
        token.chmod(0o600)
    return {
        "RAY_TMPDIR": str(tmp),
        "RAY_AUTH_TOKEN_PATH": str(token),
        "RAY_USAGE_STATS_ENABLED": "0",  # no report to Ray's servers
        # the driver would otherwise swap 127.0.0.1 for this host's routed address; all stays on loopback
        "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
    }


@contextlib.contextmanager
def ray_cluster(callback_dir: Path) -> Iterator[Any]:
    """A head and one worker node (1 CPU each) on 127.0.0.1 in a private temp dir; shut down after.

    The nodes' processes inherit ``PYTHONPATH``, so that the workers can unpickle the callback; the sweep
    drivers inherit the rest of :func:`ray_env` and the authentication mode from ``os.environ``.
    """
    from ray.cluster_utils import Cluster

    tmp = tempfile.mkdtemp(prefix="tbray")  # short: Ray's unix sockets live under it
    env = ray_env(Path(tmp))
    env["PYTHONPATH"] = os.pathsep.join([str(callback_dir), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    saved = {k: os.environ.get(k) for k in [*env, "RAY_AUTH_MODE"]}
    os.environ.update(env)
    cluster = None
    try:
        head = {"num_cpus": 1, "node_ip_address": "127.0.0.1", "include_dashboard": False}
        cluster = Cluster(initialize_head=True, head_node_args=head, enable_token_auth=True)
        cluster.add_node(num_cpus=1, node_ip_address="127.0.0.1")
        cluster.wait_for_nodes()
        yield cluster
    finally:
        if cluster is not None:
            cluster.shutdown()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        shutil.rmtree(tmp, ignore_errors=True)


def towerbench(args: list[str], cwd: Path, **env: str) -> subprocess.Popen[str]:
    exe = shutil.which("towerbench", path=os.pathsep.join([str(Path(sys.executable).parent), os.environ["PATH"]]))
    assert exe is not None, "the towerbench console script is not installed"
    full_env = {**os.environ, **env}
    full_env.pop("HYDRA_FULL_ERROR", None)
    return subprocess.Popen(
        [exe, *args], cwd=cwd, env=full_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def run(args: list[str], cwd: Path, timeout: float = 240, **env: str) -> tuple[int, str]:
    proc = towerbench(args, cwd, **env)
    _, err = proc.communicate(timeout=timeout)
    return proc.returncode, err


def read_jsonl(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def is_record(line: str) -> bool:
    """Whether a results line is a whole JSON record (not the torn last line of a killed job)."""
    try:
        return isinstance(json.loads(line), dict)
    except json.JSONDecodeError:
        return False


def trials(sweep: Path) -> dict[str, dict[str, Any]]:
    """``{trial_id: record}`` over the sweep's job dirs; every trial must be there exactly once."""
    records = [r for f in sorted(sweep.glob("*/results.jsonl")) for r in read_jsonl(f)]
    ids = [r["trial_id"] for r in records]
    assert len(ids) == len(set(ids)), "a trial is in the sweep twice"
    return {r["trial_id"]: r for r in records}


def outcomes(trials: dict[str, dict[str, Any]]) -> dict[tuple[Any, ...], tuple[Any, ...]]:
    """``{(planner, region, space, query, run, seed): (status, executable, joint_path)}`` of a sweep's trials.

    Keyed by the seed-determining fields, not ``trial_id``: the identity also holds the code commit, which a
    commit made while the tests run would change between two sweeps.
    """
    out = {}
    for r in trials.values():
        out[(r["planner"], r["region"], r["space"], r["query"], r["run"], r["seed"])] = (
            r["status"],
            r["executable"],
            r.get("joint_path"),
        )
    assert len(out) == len(trials)
    return out


@pytest.fixture(scope="module")
def joblib_sweep(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    """The reference: the same sweep under the joblib launcher."""
    sweep = tmp_path_factory.mktemp("joblib") / "sweep"
    args = ["run", "-m", f"planner={PLANNERS}", f"region={REGIONS}", *FAST, "hydra/launcher=joblib"]
    rc, err = run([*args, "hydra.launcher.n_jobs=2", f"hydra.sweep.dir={sweep}"], sweep.parent)
    assert rc == 0, err
    return trials(sweep)


# --------------------------------------------------------------------------- Ray, two nodes
@pytest.mark.slow
def test_ray_sweep_on_two_nodes_equals_joblib(
    tmp_path: Path, callback_dir: Path, joblib_sweep: dict[str, dict[str, Any]]
) -> None:
    sweep = tmp_path / "sweep"
    args = ["run", "-m", *RAY, NODE_CALLBACK, f"planner={PLANNERS}", f"region={REGIONS}", *FAST]
    with ray_cluster(callback_dir) as cluster:
        nodes = {n.node_id for n in [cluster.head_node, *cluster.worker_nodes]}
        rc, err = run([*args, f"hydra.sweep.dir={sweep}"], callback_dir, RAY_ADDRESS=cluster.address)
    assert rc == 0, err
    # every job in its own dir under the sweep dir, named as Hydra's sweep.subdir says
    jobs = sorted(p.parent.name for p in sweep.glob("*/results.jsonl"))
    expected = [f"{i}_{p}_region{r}" for i, (p, r) in enumerate((p, r) for p in PLANNERS.split(",") for r in "123")]
    assert jobs == sorted(expected)
    # the jobs ran on both nodes
    ran_on = {json.loads((sweep / j / "ray_node.json").read_text())["node_id"] for j in jobs}
    assert ran_on == nodes, f"jobs ran on {ran_on}, cluster nodes are {nodes}"
    # every trial once, the same trials as joblib's, with the same outcomes and joint paths
    got = trials(sweep)
    assert outcomes(got) == outcomes(joblib_sweep)
    assert sum(r["executable"] for r in got.values()) >= 6  # the comparison compares paths, not only failures
    # the leaderboard merges the job dirs and names where they came from
    from towerbench.report import data as leaderboard_data

    merged = leaderboard_data.load_results(sweep)
    assert len(merged.records) == len(got) and len(merged.files) == len(jobs)
    assert [h["hostname"] for h in leaderboard_data.hosts(merged.records)] == [socket.gethostname()]


@pytest.mark.slow
def test_killed_worker_node_loses_no_finished_trial_and_the_rerun_resumes(tmp_path: Path, callback_dir: Path) -> None:
    sweep = tmp_path / "sweep"
    # PRM* plans for its whole budget: each trial takes its 0.5 s, so the kill lands part-way in a job
    args = ["run", "-m", *RAY, NODE_CALLBACK, "planner=ompl_prm_star", f"region={REGIONS}", "queries=[0,1,2]"]
    args += ["runs=3", "time_limit=0.5", "record=false", "progress=false", f"hydra.sweep.dir={sweep}"]
    no_retry = "+hydra.launcher.ray.remote.max_retries=0"  # else Ray reruns the lost job itself
    with ray_cluster(callback_dir) as cluster:
        (worker,) = cluster.worker_nodes
        proc = towerbench([*args, no_retry], callback_dir, RAY_ADDRESS=cluster.address)
        try:
            killed = None
            deadline = time.monotonic() + 180
            while killed is None and time.monotonic() < deadline and proc.poll() is None:
                for info in sweep.glob("*/ray_node.json"):
                    text, results = info.read_text(), info.parent / "results.jsonl"
                    on_worker = is_record(text) and json.loads(text)["node_id"] == worker.node_id  # whole file
                    if on_worker and results.exists() and 1 <= len(results.read_text().splitlines()) < PER_JOB:
                        killed = info.parent
                        break
                time.sleep(0.05)
            assert killed is not None, "no job ran part-way on the worker node"
            cluster.remove_node(worker, allow_graceful=False)
            _, err = proc.communicate(timeout=120)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
        assert proc.returncode != 0, "a sweep whose node died must not exit 0"
        # finished trials are on disk, flushed per trial (a torn last line at most)
        before = {f.parent.name: f.read_text().splitlines() for f in sweep.glob("*/results.jsonl")}
        finished = {f: [ln for ln in lines if is_record(ln)] for f, lines in before.items()}
        assert 1 <= len(finished[killed.name]) < PER_JOB
        for info in sweep.glob("*/ray_node.json"):  # the lock goes with the job's process
            pid = json.loads(info.read_text())["pid"]
            with contextlib.suppress(ProcessLookupError):
                for _ in range(300):
                    os.kill(pid, 0)
                    time.sleep(0.1)
        cluster.add_node(num_cpus=1, node_ip_address="127.0.0.1")
        cluster.wait_for_nodes()
        rc, err = run(args, callback_dir, RAY_ADDRESS=cluster.address)
    assert rc == 0, err
    got = trials(sweep)
    assert len(got) == 3 * PER_JOB
    for job, lines in finished.items():
        after = (sweep / job / "results.jsonl").read_text().splitlines()
        kept = [ln for ln in lines if json.loads(ln)["trial_id"] in got]
        assert after[: len(kept)] == kept == lines, f"{job}: a finished trial was lost or redone"


# --------------------------------------------------------------------------- failures
@pytest.mark.parametrize(
    "launcher",
    [
        pytest.param(
            [
                "hydra/launcher=ray",
                # a local Ray instance (the default), on loopback and without its dashboard
                "+hydra.launcher.ray.init._node_ip_address=127.0.0.1",
                "+hydra.launcher.ray.init.include_dashboard=false",
            ],
            id="ray",
        ),
        pytest.param(["hydra/launcher=submitit_local"], id="submitit_local", marks=needs_submitit),
        pytest.param(["hydra/launcher=joblib"], id="joblib"),
    ],
)
def test_a_failing_job_is_named_and_fails_the_sweep(tmp_path: Path, launcher: list[str]) -> None:
    ray_tmp = Path(tempfile.mkdtemp(prefix="tbray"))
    try:
        args = ["run", "-m", *launcher, "planner=a_star", "region=1,7", *FAST, f"hydra.sweep.dir={tmp_path / 's'}"]
        rc, err = run(args, tmp_path, RAY_ADDRESS="", **ray_env(ray_tmp))
    finally:
        shutil.rmtree(ray_tmp, ignore_errors=True)
    assert rc == 2, err
    assert "Traceback" not in err
    (line,) = [ln for ln in err.splitlines() if ln.startswith("towerbench: error:")]
    assert "job 1 (planner=a_star region=7 " in line and "unknown region 7" in line, line


# --------------------------------------------------------------------------- submitit
@needs_submitit
@pytest.mark.slow
def test_submitit_local_sweep_equals_joblib(tmp_path: Path, joblib_sweep: dict[str, dict[str, Any]]) -> None:
    sweep = tmp_path / "sweep"
    args = ["run", "-m", "hydra/launcher=submitit_local", f"planner={PLANNERS}", "region=2", *FAST]
    rc, err = run([*args, f"hydra.sweep.dir={sweep}"], tmp_path)
    assert rc == 0, err
    got = trials(sweep)
    expected = {k: v for k, v in outcomes(joblib_sweep).items() if k[1] == 2}
    assert len(got) == 3 and outcomes(got) == expected


@needs_submitit
def test_slurm_launcher_config_composes_with_its_documented_keys() -> None:
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra
    from hydra_plugins.hydra_submitit_launcher.config import SlurmQueueConf

    from towerbench.experiment.config import register_configs

    register_configs()
    GlobalHydra.instance().clear()
    overrides = ["hydra/launcher=submitit_slurm", "hydra.launcher.partition=cpu"]
    with initialize_config_module("towerbench.conf", version_base="1.3"):
        cfg = compose("run", overrides=overrides, return_hydra_config=True)
    launcher = cfg.hydra.launcher
    assert set(launcher) == {"_target_", *SlurmQueueConf.__dataclass_fields__}  # every plugin key, nothing else
    assert launcher._target_.endswith("submitit_launcher.SlurmLauncher")
    assert (launcher.cpus_per_task, launcher.tasks_per_node, launcher.nodes, launcher.partition) == (1, 1, 1, "cpu")
    assert launcher.timeout_min == 240 and launcher.submitit_folder.endswith("/.submitit/%j")


def test_ray_launcher_config_gives_each_job_one_cpu_and_a_fresh_worker() -> None:
    import ray
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    from towerbench.experiment.config import register_configs

    register_configs()
    GlobalHydra.instance().clear()
    with initialize_config_module("towerbench.conf", version_base="1.3"):
        cfg = compose("run", overrides=["hydra/launcher=ray"], return_hydra_config=True)
    remote = OmegaConf.to_container(cfg.hydra.launcher.ray.remote)
    assert remote == {"num_cpus": 1, "max_calls": 1}
    assert cfg.hydra.launcher.ray.init == {"address": None, "object_store_memory": None}
    ray.remote(**remote)(lambda: None)  # options ray.remote() accepts for a task (the launcher passes them so)
