"""The learned sampler trained on tower variants and evaluated on a held-out one, end to end (small settings)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from towerbench.planners.learned_model import SamplerModel

from towerbench.errors import ConfigError
from towerbench.queries.generator import iter_candidates
from towerbench.queries.model import load_split
from towerbench.training.sampler import evaluate_main, train_sampler
from towerbench.training.sampler_heldout import endpoint_key
from towerbench.training.sampler_variants import candidates
from towerbench.world import variant_world

#: The committed screened test queries of the held-out variant (``towerbench gen-queries ... out=...``).
QUERIES_DIR = Path(__file__).resolve().parents[2] / "leaderboard" / "rl" / "queries"


def test_fast_candidates_are_iter_candidates() -> None:
    world = variant_world("bolts3", 3)
    try:
        a = [c for _, c in zip(range(4), candidates(world, np.random.default_rng(4)), strict=False)]
        b = [c for _, c in zip(range(4), iter_candidates(world, np.random.default_rng(4)), strict=False)]
    finally:
        world.close()
    assert len(a) == len(b) == 4
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.start_position, y.start_position) and np.array_equal(x.goal_position, y.goal_position)
        assert np.array_equal(x.tool_rotation, y.tool_rotation) and x.branch == y.branch


def test_train_on_a_variant_evaluate_on_a_held_out_one(tmp_path: Path) -> None:
    model_path = tmp_path / "variants.npz"
    train = [
        f"out={model_path}", "train_variants=[bolts3]", "regions=[3]", "n_train=3", "n_tune=1", "runs=1",
        "iterations=60", "tune_lams=[0.25,0.5]", "tune_seeds=1", "tune_time_limit=0.2", "max_components=2",
    ]  # fmt: skip
    model, path, seconds = train_sampler(train)
    meta = SamplerModel.load(path).metadata
    assert meta["train_variants"] == ["bolts3"] and meta["lam"] in (0.25, 0.5)
    assert set(meta["lam_tuning"]) == {"uniform", "0.25", "0.5"}
    assert meta["training_queries"]["bolts3/3"] and meta["successes"]["bolts3/3"] >= 1
    assert not set(meta["training_queries"]["bolts3/3"]) & set(meta["tuning_queries"]["bolts3/3"])
    # the held-out variant's screened test queries are none of the training or tuning queries
    test = load_split(1, "test", variant="k_bracing", directory=QUERIES_DIR)
    assert not {endpoint_key(q) for q in test} & {tuple(e) for e in meta["query_endpoints"]}

    out = tmp_path / "table.md"
    argv = [
        "variant=k_bracing", f"model={model_path}", "regions=[1]", "max_queries=1", "seeds=2",
        "budgets=[0.05,0.1]", f"queries_dir={QUERIES_DIR}", f"out={out}",
    ]  # fmt: skip
    assert evaluate_main(argv) == 0
    table = out.read_text()
    assert "tower variants `bolts3`" in table and "tower variant `k_bracing` (never trained or tuned on)" in table
    assert f"`{test[0].name}`" in table and "region1.k_bracing.test.json" in table
    rows = [line for line in table.splitlines() if line.startswith("| `") or line.startswith("| **all**")]
    assert len(rows) == 4 and sum("`learned`" in r for r in rows) == 2
    assert "**Verdict:**" in table and "eval-sampler variant=k_bracing" in table
    assert seconds < 60
    # a variant the model was trained on is not held out
    with pytest.raises(ConfigError, match="trained on variant 'bolts3'"):
        evaluate_main(["variant=bolts3", f"model={model_path}", "regions=[1]", f"out={tmp_path / 'no.md'}"])


def test_bad_variant_names_raise() -> None:
    with pytest.raises(ConfigError, match="train_variants must list tower variants"):
        train_sampler(["train_variants=[nope]", "regions=[3]"])
