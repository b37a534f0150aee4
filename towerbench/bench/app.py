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
import difflib
import itertools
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


def _raised_by_config_libs(err: BaseException) -> bool:
    """Whether the innermost frame of ``err`` is in Hydra or OmegaConf (config composition)."""
    tb = err.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    module = tb.tb_frame.f_globals.get("__name__", "") if tb is not None else ""
    return module.split(".")[0] in ("hydra", "omegaconf")


def user_error(err: BaseException) -> TowerbenchError:
    """A one-line :class:`TowerbenchError` for a Hydra/OmegaConf error caused by the user's overrides."""
    msg = str(err)
    missing = re.search(r"Could not find '(planner|region)/([^']*)'", msg)
    if missing:
        group, name = missing.groups()
        options = _group_options(group)
        opts = ", ".join(options)
        if group == "planner":
            close = difflib.get_close_matches(name, options, n=3, cutoff=0.5)
            hint = f"did you mean {', '.join(close)}?" if close else f"available: {opts}"
            return UnknownPlannerError(f"unknown planner {name!r}; {hint}")
        return UnknownRegionError(f"unknown region {name!r}; available: {opts}")
    parts = [_first_line(msg) or type(err).__name__]
    cause = err.__cause__
    if cause is not None and _first_line(str(cause)) and _first_line(str(cause)) not in parts[0]:
        parts.append(_first_line(str(cause)))
    return ConfigError("invalid config: " + ": ".join(parts))


_INT_GROUP_VALUE = re.compile(r"^(?P<key>[+~]{0,2}region)=(?P<vals>\d+(?:\s*,\s*\d+)*)$")


def quote_group_ints(args: Sequence[str]) -> list[str]:
    """``region=2`` → ``region="2"`` (and ``region=1,2`` → ``region="1","2"``).

    Hydra parses ``2`` as an int and refuses it as a config-group choice; the region files are named
    ``1.yaml`` … so the override must be a string.
    """
    out = []
    for a in args:
        m = _INT_GROUP_VALUE.match(a)
        if m:
            vals = ",".join(f'"{v.strip()}"' for v in m["vals"].split(","))
            a = f"{m['key']}={vals}"
        out.append(a)
    return out


def _expand(overrides: Sequence[str], limit: int = 256) -> list[list[str]]:
    """The job override lists of a sweep (at most ``limit``), hydra.* overrides left out."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    choices: list[list[str]] = []
    for o in OverridesParser.create().parse_overrides(list(overrides)):
        key = o.get_key_element()
        if key.lstrip("+~").startswith("hydra"):
            continue
        if o.is_sweep_override():
            choices.append(quote_group_ints([f"{key}={v}" for v in o.sweep_string_iterator()]))
        else:
            choices.append([o.input_line])
    return [list(c) for c in itertools.islice(itertools.product(*choices), limit)]


def prevalidate(overrides: Sequence[str]) -> None:
    """Compose and validate every job of the (sweep) overrides before Hydra starts any job.

    Raises:
        TowerbenchError: The first user error, as a one-line message.
    """
    from hydra import compose, initialize_config_module

    with initialize_config_module(CONFIG_MODULE, version_base=VERSION_BASE):
        for job in _expand(overrides):
            validate(compose(CONFIG_NAME, overrides=job))


def run_app(argv: Sequence[str]) -> int:
    """Run ``towerbench run`` with Hydra command-line arguments; returns the exit status.

    Supports Hydra's flags (``-m``/``--multirun``, ``--cfg job``, ``--help``, …) and override grammar.
    Every job's config is composed and validated first, so a bad value in a sweep fails before any job
    runs; errors inside a single-run job are re-raised here (one line, no Hydra report).

    Raises:
        TowerbenchError: A user error (the CLI prints it as one line and exits 2).
    """
    import hydra
    from hydra._internal.utils import get_args_parser  # the parser hydra.main itself uses
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    register_configs()
    # flags may follow overrides (argparse stops at the first positional run otherwise)
    flags = [a for a in argv if a in ("-m", "--multirun")]
    argv = flags + quote_group_ints([a for a in argv if a not in flags])
    failure: dict[str, TowerbenchError] = {}

    def task(cfg: DictConfig) -> dict[str, Any] | None:
        try:
            return run_job(cfg)
        except TowerbenchError as err:
            if multirun:  # other processes: let the launcher carry it back
                raise
            failure["error"] = err
            return None

    task.__module__ = run_job.__module__
    task.__qualname__ = run_job.__qualname__
    try:
        with _hydra_process_state(argv):
            args = get_args_parser().parse_args(argv)
            multirun = bool(args.multirun)
            if not (args.help or args.hydra_help or args.cfg or args.info or args.shell_completion):
                prevalidate(args.overrides)
            app = hydra.main(
                config_path=f"pkg://{CONFIG_MODULE}", config_name=CONFIG_NAME, version_base=VERSION_BASE
            )
            app(task)()
    except TowerbenchError:
        raise
    except (HydraException, OmegaConfBaseException) as err:
        raise user_error(err) from err
    except (ValueError, TypeError, KeyError) as err:
        if not _raised_by_config_libs(err):
            raise  # a bug, not a user error: keep the traceback
        raise user_error(err) from err
    except SystemExit as err:  # argparse (bad flags, --help) exits; keep its status
        return int(err.code) if isinstance(err.code, int) else (0 if err.code is None else 2)
    finally:
        _clear_global_hydra()
    if "error" in failure:
        raise failure["error"]
    return 0


def _clear_global_hydra() -> None:
    """Let a later in-process call (tests, notebooks) initialize Hydra again."""
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
