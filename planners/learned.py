"""``learned``: RRT* Connect whose uniform samples are partly drawn from a learned distribution.

In the spirit of learned sampling distributions for motion planning (Ichter, Harrison & Pavone, ICRA
2018): a conditional density of waypoints given the query, fitted to successful paths of a reference
planner on the training queries (:mod:`towerbench.training.sampler`), biases where the trees grow.

Sampling: the core's goal bias first (the other root with probability ``goal_bias``), otherwise with
probability ``lam`` a sample of the model, and uniform over the bounds with probability ``1 − lam``.
The uniform part keeps the planner probabilistically complete whatever the model says. A model sample
outside the bounds is redrawn (``max_redraws`` times, then uniform). Everything else — steering,
choose-parent, rewiring, Connect, the goal bias, the switches (all off) — is ``rrt_star_connect``'s, so a
comparison with it isolates the sampler.

Why this model (:mod:`towerbench.planners.learned_model`): a Gaussian mixture per region in a
query-normalized frame (origin at the start, x along start→goal, scaled by ‖goal − start‖, roll fixed by
the world up axis), fitted by EM in numpy.

* Cheap: a few dozen parameters per region; sampling costs microseconds next to a motion check.
* CPU only, no torch at inference (nor at training): the core runs on a bare numpy install.
* Honest: the density is inspectable (means and covariances in metres relative to the query), the
  region is read from the problem's bounds (no hidden access to the world), and with ``lam = 0`` the
  planner is exactly ``rrt_star_connect``.
* Small: the shipped model is a few kB (< 5 MB budget); the queries are few (tens per region), too few
  for a CVAE like Ichter et al.'s to be anything but over-fitted.

Task space only (the frame is defined on end-effector positions).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from towerbench.planners.bbirrt import RRTStarConnect
from towerbench.planners.learned_model import SamplerModel, query_frame

from towerbench.planner import Deadline, Param
from towerbench.problem_api import ProblemAPI
from towerbench.types import State

#: The shipped model, relative to the packaged assets.
DEFAULT_MODEL = ("models", "learned_sampler.npz")


def default_model_path() -> Path:
    """Path of the shipped trained model."""
    # importlib.resources rather than towerbench.resources: plugins import only the planner API
    return Path(str(resources.files("towerbench.assets"))).joinpath(*DEFAULT_MODEL)


@functools.lru_cache(maxsize=8)
def _load_cached(path: str, mtime_ns: int) -> SamplerModel:
    # keyed on the modification time, so a retrained file is picked up; the model is read-only
    del mtime_ns
    return SamplerModel.load(path)


def load_model(path: str | Path | None = None) -> SamplerModel:
    """Load (and cache) a sampler model; ``None`` is the shipped one."""
    p = Path(default_model_path() if path is None else path)
    try:
        mtime = p.stat().st_mtime_ns
    except OSError:
        mtime = -1  # SamplerModel.load raises the typed error
    return _load_cached(str(p), mtime)


class LearnedSamplerRRTConnect(RRTStarConnect):
    """RRT* Connect with λ·(learned waypoint density) + (1 − λ)·uniform sampling.

    Its own parameters are ``lam``, ``model``, ``region`` and ``max_redraws``; all others are
    ``rrt_star_connect``'s, at its defaults, so a comparison with it isolates the sampler (the BAS,
    objective and informed parameters are unused: those switches are off). ``goal_bias`` applies before
    the learned/uniform mix.
    """

    name: ClassVar[str] = "learned"
    #: Task space only: the fitted density lives in a frame of tool-tip positions (not ``task_free``'s tilt).
    spaces: ClassVar[tuple[str, ...]] = ("task",)
    defaults: ClassVar[dict[str, Any]] = {
        **RRTStarConnect.defaults,
        "lam": 0.5,
        "model": None,
        "region": None,
        "max_redraws": 10,
    }
    params_spec: ClassVar[dict[str, Param]] = {
        **RRTStarConnect.params_spec,
        "lam": Param(float, low=0.0, high=1.0, doc="probability λ that a free sample comes from the model"),
        "model": Param((str, os.PathLike), nullable=True, doc="path of a trained .npz model; null = the shipped one"),
        "region": Param((str, int), nullable=True, doc="which region's mixture; null = recognised from the bounds"),
        "max_redraws": Param(int, low=0, doc="redraws of a model sample outside the bounds before a uniform one"),
    }

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        self._model: SamplerModel | None = None

    @property
    def model(self) -> SamplerModel:
        """The sampler model (loaded on first use)."""
        if self._model is None:
            self._model = load_model(self.params["model"])
        return self._model

    def _free_sampler(self, problem: ProblemAPI, deadline: Deadline) -> Callable[[np.random.Generator], State]:
        lam = float(self.params["lam"])
        uniform = super()._free_sampler(problem, deadline)
        if lam <= 0.0:
            return uniform  # exactly rrt_star_connect (same random stream)
        model = self.model
        lower = np.asarray(problem.lower, dtype=float)
        upper = np.asarray(problem.upper, dtype=float)
        start = np.asarray(problem.start, dtype=float)
        goal = np.asarray(problem.goal, dtype=float)
        if np.linalg.norm(goal - start) < 1e-9:
            return uniform
        region = self.params["region"]
        key = model.region_of(lower, upper) if region is None else str(region)
        mixture = model.mixture(key)
        # the frame depends only on the query: compute it once per search
        rot, scale = query_frame(start, goal, model.up)
        max_redraws = int(self.params["max_redraws"])

        def sample(rng: np.random.Generator) -> State:
            if rng.random() >= lam:
                return uniform(rng)
            for k in range(max_redraws + 1):
                if k > 0 and deadline.expired():
                    break
                x = start + scale * (rot @ mixture.sample(rng, 1)[0])
                if np.all(x >= lower) and np.all(x <= upper):
                    return x
            return uniform(rng)

        return sample
