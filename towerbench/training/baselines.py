"""RL baselines on the tower env: PPO, SAC and SAC+HER over seeds, learning curves and a results table.

One command regenerates everything under ``leaderboard/rl/`` (see ``docs/envs.md``)::

    python -m towerbench.training.baselines --steps 10000 --seeds 0 1 2 --eval-freq 1000

Each (algorithm, seed) is one ``towerbench train`` run (:func:`towerbench.training.sb3.train`) on the
documented task (:data:`TASK`): region 2, episodes drawn from the ``train`` split, an ``EvalCallback`` on the
held-out ``test`` split every ``--eval-freq`` steps (one deterministic episode per held-out query). The run
directories stay in ``--runs`` (models, SB3 logs); the report is rebuilt from them after every run, so an
interrupted sweep still leaves a table of exactly what finished. ``--report-only`` rebuilds it without
training.
"""

from __future__ import annotations

import argparse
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


def main(argv: Sequence[str] | None = None) -> int:
    """Run the baselines in sequence (skipping finished runs) and write the report; returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m towerbench.training.baselines", description=__doc__)
    parser.add_argument("--steps", type=int, default=10000, help="env steps per run (default 10000)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--baselines", nargs="+", choices=list(BASELINES), default=list(BASELINES))
    parser.add_argument("--eval-freq", type=int, default=1000, help="env steps between evaluations")
    parser.add_argument("--runs", type=Path, default=Path("outputs/rl_baselines"), help="run directories")
    parser.add_argument("--out", type=Path, default=Path("leaderboard/rl"), help="report directory")
    parser.add_argument("--report-only", action="store_true", help="rebuild the report from finished runs")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    from towerbench.training.sb3 import compose_config, train

    seeds = " ".join(map(str, args.seeds))
    command = (
        "python -m towerbench.training.baselines "
        + f"--steps {args.steps} --seeds {seeds} --eval-freq {args.eval_freq}"
    )
    if args.baselines != list(BASELINES):
        command += " --baselines " + " ".join(args.baselines)
    if args.out != Path("leaderboard/rl"):
        command += f" --out {args.out}"
    if not args.report_only:
        for seed in args.seeds:  # seed-major: an interrupted sweep has every baseline on its first seeds
            for name in args.baselines:
                run = args.runs / name / f"seed{seed}"
                if (run / "eval.json").is_file():
                    ev = json.loads((run / "eval.json").read_text())
                    if ev.get("total_timesteps") == args.steps:
                        log.info("%s seed %d: done already (%s)", name, seed, run)
                        continue
                log.info("%s seed %d: training %d steps into %s", name, seed, args.steps, run)
                summary = train(compose_config(run_overrides(name, seed, args.steps, args.eval_freq, run)))
                log.info(
                    "%s seed %d: held-out success %.0f %% after %.0f s",
                    name, seed, 100 * summary["success_rate"], summary["train_time_s"],
                )  # fmt: skip
                report(args.runs, args.out, command)
    report(args.runs, args.out, command)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
