"""The ``towerbench`` console script.

Sub-commands take Hydra-style ``key=value`` overrides::

    towerbench run planner=bbirrt region=2          # the benchmark (a Hydra app; -m for sweeps)
    towerbench export region=2 out=DIR              # URDFs + scene.json
    towerbench show region=2 [query=0] [out=F.png]  # a picture of the region
    towerbench leaderboard results=DIR [out=DIR]    # tables and plots from results
    towerbench planners                             # list registered planners

User errors (unknown region or planner, bad overrides, invalid queries) print one line on stderr and
exit with status 2, never a traceback.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable, Sequence
from typing import Any

from towerbench.errors import ConfigError, TowerbenchError

log = logging.getLogger("towerbench")

USAGE = """usage: towerbench <command> [key=value ...]

commands:
  run           plan (Hydra app): planner=<name> region=<1|2|3> [space=task|joint] [runs=N] [-m for sweeps]
  export        region=<N> out=<DIR> [climb=<m>] [margin=<m>]: tower/robot URDF + scene.json
  show          region=<N> [query=<k>] [out=<file.png>]: render the region with the robot at start and goal
  leaderboard   results=<DIR> [out=<DIR>]: aggregate results.jsonl files into tables and plots
  gen-queries   region=<N> [n=<count>] [seed=<s>]: regenerate a frozen query set (maintainers)
  train         algo=<sac|td3|ppo> region=<N> [out=<DIR>]: SB3 training on TowerArm-v0 (needs the [rl] extra)
  train-sampler out=<file.npz> [seed=..]: refit the learned sampler on the training queries (CPU, minutes)
  eval-sampler  [seeds=10]: learned vs uniform sampling on held-out queries -> leaderboard/learned_sampler.md
  perf          [n=..]: collision-check cost and agreement, fast vs exact; planners side by side
  planners      list registered planners
  register      region=<N> [seed=<s>] [out=<DIR>]: simulated scan + PL-ICP registration of the digital twin
  execute       region=1 query=<test_a|test_b|k> planner=<name>: plan, then execute in simulation
"""


def parse_overrides(args: Sequence[str], allowed: dict[str, Any]) -> dict[str, Any]:
    """Parse ``key=value`` arguments (values typed by YAML rules) against allowed keys with defaults."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    bad = [a for a in args if "=" not in a or a.startswith("=")]
    if bad:
        raise ConfigError(f"malformed argument(s) {bad}: expected key=value")
    try:
        given = OmegaConf.to_container(OmegaConf.from_dotlist(list(args)))
    except OmegaConfBaseException as err:
        raise ConfigError(f"malformed overrides: {err}") from err
    unknown = set(given) - set(allowed)
    if unknown:
        raise ConfigError(f"unknown key(s) {sorted(unknown)}; allowed: {sorted(allowed)}")
    out = {**allowed, **given}
    missing = [k for k, v in out.items() if v is _REQUIRED]
    if missing:
        raise ConfigError(f"missing required key(s): {missing}")
    return out


_REQUIRED = object()


def _cmd_export(args: Sequence[str]) -> int:
    from towerbench.export import export_region

    o = parse_overrides(args, {"region": 2, "out": _REQUIRED, "climb": None, "margin": 0.005})
    path = export_region(o["region"], o["out"], margin=float(o["margin"]), climb=o["climb"])
    print(f"wrote {path.parent}/tower.urdf, robot.urdf, {path.name}")
    return 0


def _cmd_show(args: Sequence[str]) -> int:
    from towerbench.render import render_region

    o = parse_overrides(args, {"region": 2, "query": 0, "out": None, "width": 640, "height": 480})
    out = o["out"] or f"towerbench_region{o['region']}.png"
    path = render_region(o["region"], int(o["query"]), out, width=int(o["width"]), height=int(o["height"]))
    print(f"wrote {path}")
    return 0


def _cmd_gen_queries(args: Sequence[str]) -> int:
    from towerbench.query_gen import generate_and_save

    o = parse_overrides(args, {"region": _REQUIRED, "n": 24, "seed": 0})
    path = generate_and_save(int(o["region"]), n=int(o["n"]), seed=int(o["seed"]))
    print(f"wrote {path}")
    return 0


def _cmd_planners(args: Sequence[str]) -> int:
    from towerbench.planner import available_planners

    parse_overrides(args, {})
    print("\n".join(available_planners()))
    return 0


def _cmd_run(args: Sequence[str]) -> int:
    from towerbench.bench.app import run_app

    return run_app(list(args))


def _cmd_leaderboard(args: Sequence[str]) -> int:
    from towerbench.bench.leaderboard import leaderboard_main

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
    "train": _cmd_optional("towerbench.envs.train", "train_main"),
    "perf": _cmd_optional("towerbench.bench.perf", "perf_main"),
    "train-sampler": _cmd_optional("towerbench.bench.train_sampler", "train_sampler_main"),
    "eval-sampler": _cmd_optional("towerbench.bench.train_sampler", "evaluate_main"),
    "register": _cmd_optional("towerbench.twin.cli", "register_main"),
    "execute": _cmd_optional("towerbench.twin.cli", "execute_main"),
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``towerbench`` console script; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(USAGE)
        return 0 if argv else 2
    cmd, rest = argv[0], argv[1:]
    if cmd not in COMMANDS:
        import difflib

        close = difflib.get_close_matches(cmd, list(COMMANDS), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        print(f"towerbench: error: unknown command {cmd!r}{hint}\n{USAGE}", file=sys.stderr)
        return 2
    try:
        return COMMANDS[cmd](rest)
    except TowerbenchError as err:
        print(f"towerbench: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("towerbench: interrupted", file=sys.stderr)
        return 130


def _swallow_exit_banner() -> None:
    """PyBullet's C runtime prints its build time to stdout at process exit: keep CLI output clean."""
    import os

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
