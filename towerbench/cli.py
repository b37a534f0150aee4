"""The ``towerbench`` console script.

Sub-commands take ``key=value`` arguments (typed by YAML rules, parsed by :mod:`towerbench.args`)::

    towerbench run planner=bbirrt region=2          # the benchmark (a Hydra app; -m for sweeps)
    towerbench export region=2 out=DIR              # URDFs + scene.json
    towerbench show region=2 [query=0] [out=F.png]  # a picture of the region
    towerbench leaderboard results=DIR [out=DIR]    # tables and plots from results
    towerbench planners                             # list registered planners
    towerbench <command> --help                     # the command's keys

User errors (unknown region or planner, bad overrides, invalid queries) print one line on stderr and
exit with status 2, never a traceback. Shell completion (bash)::

    eval "$(towerbench run -sc install=bash)"       # completes commands, and run's groups and keys
"""

from __future__ import annotations

import logging
import os
import signal
import sys
from collections.abc import Callable, Sequence

from towerbench.args import COMPLETION_FLAGS, REQUIRED, HelpRequested, format_usage, parse_overrides, wants_help
from towerbench.errors import ConfigError, TowerbenchError

log = logging.getLogger("towerbench")

USAGE = """usage: towerbench <command> [key=value ...]      (towerbench <command> --help: its keys)

commands:
  run           plan (Hydra app): planner=<name> region=<1|2|3> [space=task|joint|task_free] [split=test] [-m: sweep]
  export        region=<N> out=<DIR> [climb=<m>] [margin=<m>]: tower/robot URDF + scene.json
  show          region=<N> [query=<k>] [out=<file.png>]: render the region with the robot at start and goal
  leaderboard   results=<DIR> [out=<DIR>]: aggregate results.jsonl files into tables and plots
  gen-queries   region=<N> [space=task|joint|task_free] [variant=<v>] [n=<per split>]: screened query sets (maintainers)
  tune          [seeds=3] [params=<name>]: re-choose the measured defaults on the tuning split -> docs/planners.md
  train         algo=<sac|td3|ppo> region=<N> [out=<DIR>]: SB3 training on TowerArm-v0 (needs the [rl] extra)
  rl-baselines  [steps=10000] [seeds=[0,1,2]] [baselines=[ppo,sac]]: PPO, SAC, SAC+HER over seeds -> leaderboard/rl
  env-speed     [steps=2000] [vector=[1,2]] [profile=<steps>]: random-action steps/s of TowerArm-v0 beside PandaReach-v3
  train-sampler out=<file.npz> [seed=..]: refit the learned sampler on the training queries (CPU, minutes)
  eval-sampler  [seeds=10]: learned vs uniform sampling on held-out queries -> leaderboard/learned_sampler.md
  perf          [n=..]: collision-check cost and agreement, fast vs exact; planners side by side
  first-solution [tables=[..]] [seeds=5]: bbirrt's first solution vs OMPL RRTConnect's total, per table
  planners      list registered planners
  register      region=<N> [seed=<s>] [out=<DIR>]: simulated scan + PL-ICP registration of the digital twin
  execute       region=1 query=<test_a|test_b|k> planner=<name>: plan, then execute in simulation
"""

#: The keys (and defaults) of the sub-commands implemented here.
EXPORT_ARGS = {"region": 2, "out": REQUIRED, "climb": None, "margin": 0.005}
SHOW_ARGS = {"region": 2, "query": 0, "out": None, "width": 640, "height": 480}
GEN_QUERIES_ARGS = {"region": REQUIRED, "n": 12, "seed": 0, "space": "task", "variant": None, "out": None}
PLANNERS_ARGS: dict[str, object] = {}


def _cmd_export(args: Sequence[str]) -> int:
    from towerbench.export import export_region

    o = parse_overrides(args, EXPORT_ARGS, command="export")
    path = export_region(o["region"], o["out"], margin=float(o["margin"]), climb=o["climb"])
    print(f"wrote {path.parent}/tower.urdf, robot.urdf, {path.name}")
    return 0


def _cmd_show(args: Sequence[str]) -> int:
    from towerbench.render import render_region

    o = parse_overrides(args, SHOW_ARGS, command="show")
    out = o["out"] or f"towerbench_region{o['region']}.png"
    path = render_region(o["region"], int(o["query"]), out, width=int(o["width"]), height=int(o["height"]))
    print(f"wrote {path}")
    return 0


def _cmd_gen_queries(args: Sequence[str]) -> int:
    from towerbench.queries.generator import generate_and_save

    o = parse_overrides(args, GEN_QUERIES_ARGS, command="gen-queries")
    paths = generate_and_save(
        int(o["region"]), n=int(o["n"]), seed=int(o["seed"]), directory=o["out"], space=o["space"], variant=o["variant"]
    )
    print("wrote " + ", ".join(map(str, paths)))
    return 0


def _cmd_planners(args: Sequence[str]) -> int:
    from towerbench.planner import available_planners

    parse_overrides(args, PLANNERS_ARGS, command="planners")
    print("\n".join(available_planners()))
    return 0


def _cmd_run(args: Sequence[str]) -> int:
    from towerbench.experiment.app import run_app

    return run_app(list(args))


def _cmd_leaderboard(args: Sequence[str]) -> int:
    from towerbench.report.leaderboard import leaderboard_main

    return leaderboard_main(list(args))


def _cmd_optional(module: str, func: str) -> Callable[[Sequence[str]], int]:
    def run(args: Sequence[str]) -> int:
        import importlib

        try:
            mod = importlib.import_module(module)
        except ImportError as err:
            raise ConfigError(f"this command needs an optional part that is not installed: {err}") from err
        return int(getattr(mod, func)(list(args)))

    return run


COMMANDS: dict[str, Callable[[Sequence[str]], int]] = {
    "run": _cmd_run,
    "export": _cmd_export,
    "show": _cmd_show,
    "leaderboard": _cmd_leaderboard,
    "gen-queries": _cmd_gen_queries,
    "planners": _cmd_planners,
    "tune": _cmd_optional("towerbench.studies.tuning", "tune_main"),
    "train": _cmd_optional("towerbench.training.sb3", "train_main"),
    "rl-baselines": _cmd_optional("towerbench.training.baselines", "baselines_main"),
    "env-speed": _cmd_optional("towerbench.training.env_speed", "env_speed_main"),
    "perf": _cmd_optional("towerbench.studies.perf", "perf_main"),
    "first-solution": _cmd_optional("towerbench.studies.first_solution", "first_solution_main"),
    "train-sampler": _cmd_optional("towerbench.training.sampler", "train_sampler_main"),
    "eval-sampler": _cmd_optional("towerbench.training.sampler", "evaluate_main"),
    "register": _cmd_optional("towerbench.twin.cli", "register_main"),
    "execute": _cmd_optional("towerbench.twin.cli", "execute_main"),
}


def _summary(cmd: str) -> str:
    """What ``cmd`` does, from its line in :data:`USAGE`."""
    for line in USAGE.splitlines():
        name, _, text = line.strip().partition(" ")
        if name == cmd:
            text = text.strip()
            return text.rpartition(": ")[2] if ": " in text else text
    return ""


def _config_file_help(cmd: str, name: str) -> str:
    from towerbench.resources import conf_dir

    text = (conf_dir() / name).read_text(encoding="utf-8")
    return f"usage: towerbench {cmd} [key=value ...]   (Hydra overrides of conf/{name})\n\n{text}"


def command_keys(cmd: str) -> dict[str, object] | None:
    """The keys (and defaults) of sub-command ``cmd``, asked of the command itself; ``None`` if unknown.

    A command that reads its arguments with :func:`~towerbench.args.parse_overrides` raises
    :class:`~towerbench.args.HelpRequested` for ``--help`` before it does anything; one that prints its own
    help (or whose optional part is missing) has no keys here.
    """
    import contextlib
    import io

    if cmd not in COMMANDS or cmd in ("run", "train"):  # Hydra apps: Hydra knows their keys
        return None
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            COMMANDS[cmd](["--help"])
    except HelpRequested as req:
        return req.allowed
    except (TowerbenchError, ImportError, OSError):
        pass
    return None


def print_help(cmd: str) -> int:
    """Print the ``--help`` of sub-command ``cmd`` (not ``run``, which Hydra answers); returns 0.

    Commands that read their arguments with :func:`~towerbench.args.parse_overrides` are asked for
    their keys (it raises :class:`~towerbench.args.HelpRequested` before the command does anything, or
    the command prints its own help); ``train`` shows its Hydra config. A
    command whose optional part is missing still answers, with its summary line.
    """
    summary = _summary(cmd)
    try:
        if cmd == "train":
            text = _config_file_help(cmd, "train.yaml")
        else:
            COMMANDS[cmd](["--help"])
            return 0  # the command printed its own help
    except HelpRequested as req:
        text = format_usage(cmd, req.allowed) + f"\n{summary}\n"
    except (TowerbenchError, ImportError, OSError) as err:
        text = f"usage: towerbench {cmd} [key=value ...]\n\n{summary}\n({err})\n"
    print(text, end="")
    return 0


def _complete(argv: Sequence[str]) -> int:
    """``towerbench -sc ...``: Hydra's bash completion calls the program itself with ``-sc query=bash``.

    ``towerbench run ...`` lines are answered by Hydra (groups, options and keys of the run config);
    the first word by the command names; other commands by their keys where known.
    """
    from towerbench.experiment.app import run_app

    if len(argv) < 2 or not argv[1].startswith("query="):
        return run_app(list(argv))  # install/uninstall: Hydra prints the script for this program
    line = os.environ.get("COMP_LINE", "")
    words = line.split()
    at_new_word = line.endswith(" ") or not line
    current = "" if at_new_word else words[-1]
    if len(words) + at_new_word <= 2:  # completing the command itself
        print(" ".join(c for c in COMMANDS if c.startswith(current)))
        return 0
    if words[1] == "run":
        return run_app(list(argv))
    keys = command_keys(words[1]) or {}
    print(" ".join(f"{k}=" for k in keys if f"{k}=".startswith(current)))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``towerbench`` console script; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        if len(argv) == 2 and argv[0] == "help" and argv[1] in COMMANDS:
            argv = [argv[1], "--help"]  # towerbench help <command>
        else:
            print(USAGE)
            return 0 if argv else 2
    cmd, rest = argv[0], argv[1:]
    if cmd in COMPLETION_FLAGS:
        return _complete(argv)
    if cmd not in COMMANDS:
        import difflib

        close = difflib.get_close_matches(cmd, list(COMMANDS), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        print(f"towerbench: error: unknown command {cmd!r}{hint}\n{USAGE}", file=sys.stderr)
        return 2
    if cmd != "run":  # Hydra configures logging for run (one handler: each line once)
        logging.basicConfig(level=logging.INFO, format="%(message)s")
        if wants_help(rest):
            return print_help(cmd)
    try:
        return COMMANDS[cmd](rest)
    except HelpRequested as req:
        print(req.usage, end="")
        return 0
    except TowerbenchError as err:
        print(f"towerbench: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:  # Ctrl-C, or SIGTERM turned into a stop by the runner
        signum = getattr(err, "signum", signal.SIGINT)
        print(f"towerbench: interrupted by {signal.Signals(signum).name}", file=sys.stderr)
        return 128 + int(signum)
    except OSError as err:  # the environment, not the code: an unwritable or full output location
        where = f"{err.filename}: " if err.filename else ""
        print(f"towerbench: error: {where}{err.strerror or err}", file=sys.stderr)
        return 2


def _swallow_exit_banner() -> None:
    """PyBullet's C runtime prints its build time to stdout at process exit: keep CLI output clean."""
    try:
        sys.stdout.flush()
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
    except (OSError, ValueError):
        pass


def console_main() -> int:
    """The console-script entry point: :func:`main`, then a clean stdout at exit."""
    try:
        return main()
    finally:
        _swallow_exit_banner()


if __name__ == "__main__":
    sys.exit(console_main())
