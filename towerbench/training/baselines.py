"""RL baselines on the tower env: PPO, SAC and SAC+HER over seeds, learning curves and a results table.

One command regenerates everything under ``leaderboard/rl/`` (see ``docs/envs.md``)::

    towerbench rl-baselines steps=10000 seeds=[0,1,2] eval_freq=1000

Each (algorithm, seed) is one ``towerbench train`` run (:func:`towerbench.training.sb3.train`) on the
documented task (:data:`TASK`): region 2, episodes drawn from the ``train`` split, an ``EvalCallback`` on the
held-out ``test`` split every ``eval_freq`` steps (one deterministic episode per held-out query). The run
directories stay in ``runs`` (models, SB3 logs); the report is rebuilt from them after every run, so an
interrupted sweep still leaves a table of exactly what finished. ``report_only=true`` rebuilds it without
training. The keys and their defaults: :data:`BASELINES_ARGS`.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

#: The task every baseline runs (keys of ``conf/train.yaml``).
TASK: dict[str, Any] = {
    "region": 2,
    "control_mode": "joint_velocity",
    "max_episode_steps": 200,
    "margin": 0.005,
    "train_queries": "train",
    "eval_queries": "test",
}
#: Baseline name → (algo, env, overrides). Rewards are each env's default: TowerArm-v0 dense, TowerArmGoal-v0
#: sparse (what HER relabels).
BASELINES: dict[str, tuple[str, str, tuple[str, ...]]] = {
    "ppo": ("ppo", "TowerArm-v0", ()),
    "sac": ("sac", "TowerArm-v0", ()),
    "sac_her": ("sac", "TowerArmGoal-v0", ("her=true",)),
}
CURVE_FIELDS = ("baseline", "seed", "timesteps", "success_rate", "mean_return", "mean_length")


def run_overrides(name: str, seed: int, steps: int, eval_freq: int, out: Path) -> list[str]:
    """The ``towerbench train`` overrides of one baseline run."""
    algo, env, extra = BASELINES[name]
    task = [f"{k}={v}" for k, v in TASK.items()]
    return [
        f"algo={algo}", f"env={env}", *task, *extra, f"seed={seed}", f"total_timesteps={steps}",
        f"eval_freq={eval_freq}", "checkpoint_freq=0", "progress=false", f"out={out}",
    ]  # fmt: skip


def _curve_rows(name: str, seed: int, run: Path) -> list[dict[str, Any]]:
    """Rows of one run's ``evaluations.npz`` (success on the held-out queries at each evaluation)."""
    data = np.load(run / "evaluations.npz")
    rows = []
    for k, t in enumerate(data["timesteps"]):
        rows.append(
            {
                "baseline": name,
                "seed": seed,
                "timesteps": int(t),
                "success_rate": float(np.mean(data["successes"][k])) if len(data["successes"]) else math.nan,
                "mean_return": float(np.mean(data["results"][k])),
                "mean_length": float(np.mean(data["ep_lengths"][k])),
            }
        )
    return rows


def collect(runs: Path) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Curve rows and final summaries of every finished run under ``runs`` (``<baseline>/seed<N>/eval.json``)."""
    curves, finals = [], []
    for name in BASELINES:
        for run in sorted((runs / name).glob("seed*"), key=lambda p: int(p.name.removeprefix("seed"))):
            if not (run / "eval.json").is_file() or not (run / "evaluations.npz").is_file():
                continue  # unfinished: not reported
            seed = int(run.name.removeprefix("seed"))
            curves += _curve_rows(name, seed, run)
            ev = json.loads((run / "eval.json").read_text())
            finals.append(
                {
                    "baseline": name,
                    "seed": seed,
                    "env": ev["env"],
                    "reward_type": ev["reward_type"] or ("sparse" if ev["env"] == "TowerArmGoal-v0" else "dense"),
                    "timesteps": ev["timesteps_done"],
                    "final_success_rate": ev["success_rate"],
                    "final_collision_rate": ev["collision_rate"],
                    "final_mean_distance_m": ev["mean_final_distance"],
                    "n_eval_episodes": ev["n_episodes"],
                    "train_time_s": ev["train_time_s"],
                    "train_steps_per_s": ev["train_steps_per_s"],
                }
            )
    return curves, finals


def _write_csv(path: Path, rows: list[dict[str, Any]], fields: Sequence[str]) -> None:
    import csv

    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(fields))
        writer.writeheader()
        writer.writerows(rows)


def _table(finals: list[dict[str, Any]]) -> str:
    """The markdown table: per baseline, seeds, steps, final held-out success (mean ± std), wall time."""
    lines = [
        "| baseline | env (reward) | seeds | env steps per seed | final success on held-out queries "
        "(mean ± std over seeds) | final distance to goal (m) | train wall time per seed (s) | steps/s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in BASELINES:
        rows = [r for r in finals if r["baseline"] == name]
        if not rows:
            lines.append(f"| {name} | — | 0 (not run) | — | — | — | — | — |")
            continue
        succ = np.array([r["final_success_rate"] for r in rows])
        wall = np.array([r["train_time_s"] for r in rows])
        steps = sorted({int(r["timesteps"]) for r in rows})
        lines.append(
            f"| {name} | {rows[0]['env']} ({rows[0]['reward_type']}) | {', '.join(str(r['seed']) for r in rows)} "
            f"| {', '.join(map(str, steps))} | {100 * succ.mean():.1f} % ± {100 * succ.std():.1f} "
            f"| {np.mean([r['final_mean_distance_m'] for r in rows]):.3f} | {wall.mean():.0f} "
            f"| {np.mean([r['train_steps_per_s'] for r in rows]):.0f} |"
        )
    return "\n".join(lines) + "\n"


def _plot(curves: list[dict[str, Any]], path: Path) -> None:
    """Success rate on the held-out queries vs env steps: mean over seeds, min–max band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    for name in BASELINES:
        rows = [r for r in curves if r["baseline"] == name]
        if not rows:
            continue
        steps = sorted({r["timesteps"] for r in rows})
        per = [[r["success_rate"] for r in rows if r["timesteps"] == t] for t in steps]
        mean = np.array([np.mean(p) for p in per])
        ax.plot(steps, 100 * mean, label=f"{name} ({len({r['seed'] for r in rows})} seeds)")
        ax.fill_between(steps, [100 * min(p) for p in per], [100 * max(p) for p in per], alpha=0.2)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("success on held-out queries (%)")
    ax.set_ylim(-2, 102)
    ax.set_title(f"TowerArm region {TASK['region']}: held-out ({TASK['eval_queries']}) queries")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def report(runs: Path, out: Path, command: str) -> list[dict[str, Any]]:
    """Write ``curves.csv``, ``baselines.csv``, ``learning_curves.png`` and ``README.md`` into ``out``.

    Returns:
        The final summaries (one per finished run).
    """
    curves, finals = collect(runs)
    out.mkdir(parents=True, exist_ok=True)
    _write_csv(out / "curves.csv", curves, CURVE_FIELDS)
    _write_csv(out / "baselines.csv", finals, list(finals[0]) if finals else ["baseline"])
    if curves:
        _plot(curves, out / "learning_curves.png")
    task = ", ".join(f"{k}={v}" for k, v in TASK.items())
    text = (
        "# RL baselines on TowerArm\n\n"
        f"Task: {task}; TowerArm-v0 with its dense reward, TowerArmGoal-v0 with its sparse reward (HER). "
        "Success: the tool tip within 1 cm of the goal, deterministic policy, one episode per held-out query. "
        "Final numbers are the evaluation after the last step (`eval.json`); curves (`curves.csv`, "
        "`learning_curves.png`) are the EvalCallback's evaluations during training. Only finished runs are "
        "listed; nothing is extrapolated.\n\n"
        f"Regenerate: `{command}`\n\n" + _table(finals)
    )
    (out / "README.md").write_text(text)
    return finals


#: The keys of ``towerbench rl-baselines`` and their defaults.
BASELINES_ARGS: dict[str, Any] = {
    "steps": 10000,
    "seeds": [0, 1, 2],
    "eval_freq": 1000,
    "baselines": list(BASELINES),
    "runs": "outputs/rl_baselines",
    "out": "leaderboard/rl",
    "report_only": False,
}
#: Keys the report's "Regenerate:" command always shows (the others only when not at their default).
_SHOWN_KEYS = ("steps", "seeds", "eval_freq")


def _options(argv: Sequence[str]) -> dict[str, Any]:
    """The parsed and checked keys of ``towerbench rl-baselines``."""
    from towerbench.args import parse_overrides
    from towerbench.errors import ConfigError

    o = parse_overrides(argv, BASELINES_ARGS, command="rl-baselines")
    for key in ("steps", "eval_freq"):
        if o[key] < 1:
            raise ConfigError(f"{key}={o[key]}: {key} must be >= 1 env steps")
    if not o["seeds"] or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in o["seeds"]):
        raise ConfigError(f"seeds={o['seeds']}: seeds must be a non-empty list of integers >= 0, e.g. [0,1,2]")
    unknown = [b for b in o["baselines"] if b not in BASELINES]
    if unknown or not o["baselines"]:
        raise ConfigError(f"baselines={o['baselines']}: choose from {list(BASELINES)}, e.g. [ppo,sac]")
    return o


def regenerate_command(o: dict[str, Any]) -> str:
    """The command line the report quotes to regenerate it (``runs`` and ``report_only`` left out)."""
    from towerbench.args import format_command

    shown = {k: v for k, v in o.items() if k not in ("runs", "report_only")}
    defaults = {k: v for k, v in BASELINES_ARGS.items() if k not in _SHOWN_KEYS}
    return format_command("rl-baselines", shown, defaults)


def baselines_main(argv: Sequence[str]) -> int:
    """``towerbench rl-baselines [key=value ...]``: run the baselines in sequence (skipping finished runs)
    and write the report; returns the exit status.

    Raises:
        ConfigError: A bad key or value (the CLI prints it and exits 2).
    """
    o = _options(argv)
    from towerbench.training.sb3 import compose_config, train

    runs, out, steps = Path(o["runs"]), Path(o["out"]), int(o["steps"])
    command = regenerate_command(o)
    if not o["report_only"]:
        for seed in o["seeds"]:  # seed-major: an interrupted sweep has every baseline on its first seeds
            for name in o["baselines"]:
                run = runs / name / f"seed{seed}"
                if (run / "eval.json").is_file():
                    ev = json.loads((run / "eval.json").read_text())
                    if ev.get("total_timesteps") == steps:
                        log.info("%s seed %d: done already (%s)", name, seed, run)
                        continue
                log.info("%s seed %d: training %d steps into %s", name, seed, steps, run)
                summary = train(compose_config(run_overrides(name, seed, steps, int(o["eval_freq"]), run)))
                log.info(
                    "%s seed %d: held-out success %.0f %% after %.0f s",
                    name, seed, 100 * summary["success_rate"], summary["train_time_s"],
                )  # fmt: skip
                report(runs, out, command)
    report(runs, out, command)
    return 0
