"""``towerbench run``: the benchmark as a Hydra app (configs shipped as ``pkg://towerbench.conf``).

::

    towerbench run planner=bbirrt region=2                      # outputs/bbirrt/region2/<time>/
    towerbench run planner=bbirrt region=2 runs=50 hydra.run.dir=out/r2   # rerun: resumes
    towerbench run -m planner=bbirrt,rrt_star_connect region=1,2 hydra/launcher=joblib

Each job writes into Hydra's ``runtime.output_dir`` (never the cwd): ``results.jsonl`` (one record per
trial, flushed per trial), ``ompl_benchmark.log`` (for ``ompl_benchmark_statistics``), ``trials.mcap``
(when the recorder is installed and ``record=true``) and ``summary.txt``; the summary table also goes to
stdout. User errors — malformed overrides, an unknown planner or region, bad budgets, query indices out of
range — surface as :class:`~towerbench.errors.TowerbenchError` (one line on stderr, exit 2 in the CLI).
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from towerbench.bench.config import register_configs, validate
from towerbench.bench.runner import SUMMARY_NAME, TrialRunner, format_summary, summarize
from towerbench.errors import ConfigError, TowerbenchError, UnknownPlannerError, UnknownRegionError

CONFIG_MODULE = "towerbench.conf"
CONFIG_NAME = "run"
VERSION_BASE = "1.3"


def run_job(cfg: DictConfig) -> dict[str, Any]:
    """The Hydra task function: one job (planner × region × space); returns a small summary.

    Everything heavy (the PyBullet world) is created here, inside the job, so launchers that pickle
    tasks (joblib, submitit, Ray) never see it.
    """
    from hydra.core.hydra_config import HydraConfig

    spec = validate(cfg)
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    records = TrialRunner(spec, out_dir).run()
    rows = summarize(records)
    table = format_summary(rows)
    (out_dir / SUMMARY_NAME).write_text(table, encoding="utf-8")
    sys.stdout.write(f"results: {out_dir}\n{table}")
    sys.stdout.flush()
    return {"output_dir": str(out_dir), "summary": rows}


@contextlib.contextmanager
def _hydra_process_state(argv: Sequence[str]) -> Iterator[None]:
    """Give Hydra's argument parser ``argv`` and let its exceptions through (restored afterwards).

    ``hydra.main`` reads ``sys.argv`` and, without ``HYDRA_FULL_ERROR``, prints multi-line reports and
    exits; with it set, errors propagate and :func:`run_app` turns them into one-line messages.
    """
    old_argv = sys.argv
    old_env = os.environ.get("HYDRA_FULL_ERROR")
    sys.argv = ["towerbench run", *argv]
    os.environ["HYDRA_FULL_ERROR"] = "1"
    try:
        yield
    finally:
        sys.argv = old_argv
        if old_env is None:
            os.environ.pop("HYDRA_FULL_ERROR", None)
        else:
            os.environ["HYDRA_FULL_ERROR"] = old_env


def _first_line(text: str) -> str:
    return next((ln.strip() for ln in str(text).splitlines() if ln.strip()), "")


def _group_options(group: str) -> list[str]:
    from hydra.core.config_store import ConfigStore

    from towerbench.resources import conf_dir

    names = {p.stem for p in (conf_dir() / group).glob("*.yaml")}
    with contextlib.suppress(Exception):
        names |= {n.removesuffix(".yaml") for n in ConfigStore.instance().list(group)}
    return sorted(names)


def user_error(err: BaseException) -> TowerbenchError:
    """A one-line :class:`TowerbenchError` for a Hydra/OmegaConf error caused by the user's overrides."""
    msg = str(err)
    missing = re.search(r"Could not find '(planner|region)/([^']*)'", msg)
    if missing:
        group, name = missing.groups()
        opts = ", ".join(_group_options(group))
        if group == "planner":
            return UnknownPlannerError(f"unknown planner {name!r}; available: {opts}")
        return UnknownRegionError(f"unknown region {name!r}; available: {opts}")
    parts = [_first_line(msg) or type(err).__name__]
    cause = err.__cause__
    if cause is not None and _first_line(str(cause)) and _first_line(str(cause)) not in parts[0]:
        parts.append(_first_line(str(cause)))
    return ConfigError("invalid config: " + ": ".join(parts))


def run_app(argv: Sequence[str]) -> int:
    """Run ``towerbench run`` with Hydra command-line arguments; returns the exit status.

    Supports Hydra's flags (``-m``/``--multirun``, ``--cfg job``, ``--help``, …) and override grammar.

    Raises:
        TowerbenchError: A user error (the CLI prints it as one line and exits 2).
    """
    import hydra
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    register_configs()
    app = hydra.main(
        config_path=f"pkg://{CONFIG_MODULE}", config_name=CONFIG_NAME, version_base=VERSION_BASE
    )(run_job)
    with _hydra_process_state(argv):
        try:
            app()
        except TowerbenchError:
            raise
        except (HydraException, OmegaConfBaseException) as err:
            raise user_error(err) from err
        except SystemExit as err:  # argparse (bad flags, --help) exits; keep its status
            return int(err.code) if isinstance(err.code, int) else (0 if err.code is None else 2)
    return 0
