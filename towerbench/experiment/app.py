"""``towerbench run``: the benchmark as a plain Hydra app (configs shipped as ``pkg://towerbench.conf``).

::

    towerbench run planner=bbirrt region=2                      # outputs/bbirrt/region2/<time>/
    towerbench run planner=bbirrt region=2 runs=50 hydra.run.dir=out/r2   # rerun: resumes
    towerbench run -m planner=bbirrt,rrt_star_connect region=1,2 hydra/launcher=joblib
    towerbench run --config-dir my_conf planner=my region=2    # my_conf/planner/my.yaml

:data:`hydra_app` is ``@hydra.main`` around :func:`run_job`, so every Hydra flag and launcher works as
Hydra documents it (flags go before the overrides). The job validates its config once, at its top
(:func:`~towerbench.experiment.config.validate`), before any trial.

Each job writes into Hydra's ``runtime.output_dir`` (never the cwd): ``results.jsonl`` (one record per
trial, flushed per trial), ``ompl_benchmark/`` (one OMPL log per query, for ``ompl_benchmark_statistics``),
``trials.mcap`` (one file per attempt, when ``record=true``) and ``summary.txt``; the summary table also goes to
stdout.

Errors: :func:`run_app` lets Hydra raise instead of printing its own multi-line report (Hydra's
documented ``HYDRA_FULL_ERROR`` switch, set for the call only) and turns user errors — Hydra composition
errors (unknown option, bad override syntax, a value the schema refuses) and
:class:`~towerbench.errors.TowerbenchError` raised in a job, also in a multirun — into one
:class:`~towerbench.errors.TowerbenchError`: the console script prints one line and exits 2.
Everything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import contextlib
import difflib
import os
import re
import sys
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig

from towerbench.errors import ConfigError, TowerbenchError, UnknownPlannerError
from towerbench.experiment.config import register_configs, validate

CONFIG_MODULE = "towerbench.conf"
CONFIG_NAME = "run"
VERSION_BASE = "1.3"


def run_job(cfg: DictConfig) -> dict[str, Any]:
    """The Hydra task function: one job (planner × region × space); returns a small summary.

    The config is validated here, once, before any trial. Everything heavy (the PyBullet world) is
    created here, inside the job, so launchers that pickle tasks (joblib, submitit, Ray) never see it.

    Raises:
        TowerbenchError: A user error (bad value, unknown planner or region, unusable output dir…).
    """
    from hydra.core.hydra_config import HydraConfig

    from towerbench.experiment.runner import TrialRunner, summarize

    spec = validate(cfg)
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    runner = TrialRunner(spec, out_dir)
    records = runner.run()
    rows = summarize(records)
    table = runner.write_summary(records)  # atomic: a full disk keeps the previous summary
    sys.stdout.write(f"results: {out_dir}\n{table}")
    sys.stdout.flush()
    return {"output_dir": str(out_dir), "summary": rows}


class JobFailed(BaseException):  # noqa: N818 - a carrier, raised only between a job and run_app
    """A job's user error on its way from the job (maybe in a launcher's worker process) to :func:`run_app`.

    A ``BaseException`` on purpose: Hydra records an ``Exception`` raised by a task as a failed job and,
    when the sweep collects it, writes a line of its own ("Error executing job with overrides: …")
    before re-raising. This one passes Hydra's job machinery, so the run (a sweep: at the failed job)
    ends with the error alone. Across processes only the message travels.

    Attributes:
        error: The original error (``None`` after a round trip through pickle).
    """

    def __init__(self, message: str, error: TowerbenchError | None = None) -> None:
        super().__init__(message)
        self.error = error

    def __reduce__(self) -> tuple[type[JobFailed], tuple[str]]:
        return (JobFailed, (str(self),))


def _job_label() -> str:
    """``job <num> (<overrides>): `` in a multirun (which job of the sweep failed), else empty."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    hc = HydraConfig.get()
    if hc.mode != RunMode.MULTIRUN:
        return ""
    return f"job {hc.job.num} ({' '.join(hc.overrides.task)}): "


def task(cfg: DictConfig) -> dict[str, Any]:
    """:func:`run_job` as the Hydra task: a :class:`TowerbenchError` leaves as :class:`JobFailed`.

    In a multirun the message names the job and its overrides, so a sweep's failure says which job it was.
    """
    try:
        return run_job(cfg)
    except TowerbenchError as err:
        label = _job_label()
        raise JobFailed(label + str(err), None if label else err) from err


#: ``towerbench run`` itself: Hydra's entry point around :func:`task` (it reads ``sys.argv[1:]``).
hydra_app = hydra.main(config_path=f"pkg://{CONFIG_MODULE}", config_name=CONFIG_NAME, version_base=VERSION_BASE)(task)


def _first_line(text: str) -> str:
    return next((ln.strip() for ln in str(text).splitlines() if ln.strip()), "")


def _raised_by_config_libs(err: BaseException) -> bool:
    """Whether the innermost frame of ``err`` is in Hydra or OmegaConf (config composition)."""
    tb = err.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    module = tb.tb_frame.f_globals.get("__name__", "") if tb is not None else ""
    return module.split(".")[0] in ("hydra", "omegaconf")


def _listed_options(msg: str) -> list[str]:
    """The options Hydra lists after ``Available options in '<group>':`` (one per tab-indented line)."""
    _, sep, rest = msg.partition("Available options in")
    if not sep:
        return []
    options = []
    for line in rest.splitlines()[1:]:
        if not line.startswith("\t") or not line.strip():
            break  # the list ends where the search path (not indented) begins
        options.append(line.strip())
    return options


def _submitit_job_failure(err: BaseException) -> str | None:
    """The :class:`JobFailed` message of a job that submitit reports as failed, else ``None``.

    A submitit worker writes no result for a ``BaseException``; its launcher raises an error that holds
    the worker's stderr, where the job's own last line is ``...app.JobFailed: <message>``.
    """
    if not type(err).__module__.startswith("submitit."):
        return None
    found = re.findall(rf"^{re.escape(JobFailed.__module__)}\.JobFailed: (.+)$", str(err), flags=re.MULTILINE)
    return found[-1].strip() if found else None


def user_error(err: BaseException) -> TowerbenchError:
    """A one-line :class:`TowerbenchError` for a Hydra/OmegaConf error caused by the user's overrides.

    Args:
        err: A ``hydra.errors`` or ``omegaconf.errors`` exception (or a ValueError/TypeError/KeyError
            raised inside them) from composing a config.

    Returns:
        :class:`UnknownPlannerError` for an unknown ``planner=`` option (with close matches among the
        options Hydra found, user config dirs included), else a :class:`ConfigError`
        ``invalid config: <first line>[: <first line of the cause>]``.
    """
    msg = str(err)
    missing = re.search(r"Could not find '([\w/]+)/([^']*)'", msg)
    if missing:
        group, name = missing.groups()
        options = _listed_options(msg)
        hint = ""
        if options:
            close = difflib.get_close_matches(name, options, n=3, cutoff=0.5)
            hint = f"; did you mean {', '.join(close)}?" if close else f"; available: {', '.join(options)}"
        if group == "planner":
            return UnknownPlannerError(f"unknown planner {name!r}{hint}")
        return ConfigError(f"unknown {group} {name!r}{hint}")
    parts = [_first_line(msg) or type(err).__name__]
    cause = err.__cause__
    if cause is not None and _first_line(str(cause)) and _first_line(str(cause)) not in parts[0]:
        parts.append(_first_line(str(cause)))
    return ConfigError("invalid config: " + ": ".join(parts))


def completion_line(line: str) -> str:
    """The shell's command line as Hydra's completion expects it: the ``run`` sub-command word removed.

    Hydra's bash completion calls ``towerbench -sc query=bash`` with ``COMP_LINE`` holding what was
    typed (``towerbench run planner=bb``) and strips only the program name; ``run`` would then read
    as a malformed override.
    """
    m = re.match(r"^(\s*\S+)\s+run(\s.*|)$", line, flags=re.DOTALL)
    return f"{m[1]}{m[2]}" if m else line


@contextlib.contextmanager
def _hydra_call(argv: Sequence[str]) -> Iterator[None]:
    """Hand ``argv`` to ``hydra.main`` (it reads ``sys.argv``) and let its errors propagate; restored after.

    ``sys.argv[0]`` (the program) is kept, so Hydra names the script as the user typed it (completion
    registers for ``towerbench``); only the sub-command word ``run`` is left out. ``HYDRA_FULL_ERROR``
    is Hydra's documented switch to raise instead of printing its report; a user's own setting is kept.
    """
    saved_argv, saved_env = sys.argv, dict(os.environ)
    sys.argv = [saved_argv[0] if saved_argv else "towerbench", *argv]
    os.environ.setdefault("HYDRA_FULL_ERROR", "1")
    if "COMP_LINE" in os.environ:
        os.environ["COMP_LINE"] = completion_line(os.environ["COMP_LINE"])
    try:
        with warnings.catch_warnings():
            # conf/hydra/launcher/{ray,submitit_*}.yaml extend the plugins' configs of the same name on purpose
            warnings.filterwarnings("ignore", message=r"\s*'hydra/launcher/\w+' is validated against ConfigStore")
            yield
    finally:
        sys.argv = saved_argv
        for key in ("HYDRA_FULL_ERROR", "COMP_LINE"):
            if key in saved_env:
                os.environ[key] = saved_env[key]
            else:
                os.environ.pop(key, None)


def run_app(argv: Sequence[str]) -> int:
    """Run ``towerbench run`` with Hydra command-line arguments; returns the exit status.

    Args:
        argv: Hydra flags, then overrides (``-m``, ``--cfg job``, ``--help``, ``--config-dir D``, ``-sc``, …).

    Returns:
        0 on success; argparse's status for a malformed flag (2) or ``--help`` (0).

    Raises:
        TowerbenchError: A user error from composition or from a job, also in a multirun (the first
            failed job's error once all jobs of the sweep ran); the CLI prints it as one line, exit 2.
    """
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    register_configs()
    try:
        with _hydra_call(argv):
            hydra_app()
    except JobFailed as failed:
        # Ray re-raises a task's exception as a RayTaskError subclass of it; the original is its ``cause``
        failed = failed.cause if isinstance(getattr(failed, "cause", None), JobFailed) else failed
        raise (failed.error if failed.error is not None else TowerbenchError(str(failed))) from None
    except TowerbenchError:
        raise
    except (HydraException, OmegaConfBaseException) as err:
        raise user_error(err) from err
    except (ValueError, TypeError, KeyError) as err:
        if not _raised_by_config_libs(err):
            raise  # a bug, not a user error: keep the traceback
        raise user_error(err) from err
    except Exception as err:
        message = _submitit_job_failure(err)
        if message is None:
            raise
        raise TowerbenchError(message) from None
    except SystemExit as err:  # argparse (bad flags, --help) and Hydra's info commands exit; keep the status
        return err.code if isinstance(err.code, int) else (0 if err.code is None else 2)
    finally:
        GlobalHydra.instance().clear()  # a later in-process call (tests, notebooks) may initialize again
    return 0
