"""The learned sampling distribution of the ``learned`` planner: per-region Gaussian mixtures of waypoints.

Waypoints of successful paths are expressed in a *query-normalized frame* — origin at the start, x axis
along start→goal, lengths divided by ``‖goal − start‖``, and the roll about x fixed by the world up axis
(y = up × x, z = x × y) — so one density serves every query of a region: it learns "where paths go
relative to the straight line" (around which members, on which side). One Gaussian mixture is fitted per
region by EM (numpy only), plus a pooled mixture over all regions that serves a problem of an unknown
region. The number of components is chosen by BIC.

At inference the region is recognised from the problem's bounds (their centre is the arm's shoulder,
different in every region), so the planner needs nothing beyond :class:`~towerbench.problem_api.ProblemAPI`.

The model is stored as a ``.npz`` of plain arrays (no pickle) holding the mixtures, the region
shoulders, the up axis, JSON metadata (training queries, seeds, reference planner, towerbench version)
and a SHA-256 of all of it, checked on load.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from towerbench.errors import AssetError, ConfigError
from towerbench.types import FloatArray, State

FORMAT = "towerbench-learned-sampler/1"
#: World up axis of the tower (the generator's ``z``), fixing the roll of the query frame.
WORLD_UP = (0.0, 0.0, 1.0)
#: Key of the pooled mixture (all regions), used when a problem's region is not in the model.
POOLED = "all"
#: Bounds centres closer than this (m) identify a region.
REGION_TOLERANCE = 1e-3
_LOG_2PI = math.log(2.0 * math.pi)


# ---------------------------------------------------------------------------------------------- frame
def query_frame(start: State, goal: State, up: FloatArray = WORLD_UP) -> tuple[FloatArray, float]:
    """Rotation (columns = frame axes in world coordinates) and scale of the query-normalized frame.

    A world point ``p`` has frame coordinates ``R.T @ (p − start) / scale``.

    Args:
        start: Query start (world frame).
        goal: Query goal.
        up: World up axis; it fixes the roll about start→goal. When start→goal is parallel to it, the
            world x axis is used instead.

    Raises:
        ConfigError: ``start`` and ``goal`` coincide (the frame is undefined).
    """
    start = np.asarray(start, dtype=float)
    d = np.asarray(goal, dtype=float) - start
    scale = float(np.linalg.norm(d))
    if scale < 1e-9:
        raise ConfigError("query frame undefined: start and goal coincide")
    ex = d / scale
    ey = np.cross(np.asarray(up, dtype=float), ex)
    if np.linalg.norm(ey) < 1e-6:
        ey = np.cross(np.array([1.0, 0.0, 0.0]), ex)
    ey /= np.linalg.norm(ey)
    ez = np.cross(ex, ey)
    return np.column_stack([ex, ey, ez]), scale


def to_frame(points: FloatArray, start: State, goal: State, up: FloatArray = WORLD_UP) -> FloatArray:
    """World points ``(n, 3)`` → query-normalized coordinates."""
    rot, scale = query_frame(start, goal, up)
    return (np.atleast_2d(points) - np.asarray(start, dtype=float)) @ rot / scale


def from_frame(u: FloatArray, start: State, goal: State, up: FloatArray = WORLD_UP) -> FloatArray:
    """Query-normalized coordinates ``(n, 3)`` → world points."""
    rot, scale = query_frame(start, goal, up)
    return np.asarray(start, dtype=float) + scale * np.atleast_2d(u) @ rot.T


def resample_path(path: FloatArray, spacing: float) -> FloatArray:
    """Points every ``spacing`` along a polyline (ends included), so the density weights paths by length."""
    path = np.atleast_2d(np.asarray(path, dtype=float))
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0.0:
        return path[:1].copy()
    t = np.linspace(0.0, s[-1], max(2, int(math.ceil(s[-1] / spacing)) + 1))
    return np.column_stack([np.interp(t, s, path[:, k]) for k in range(path.shape[1])])


# ---------------------------------------------------------------------------------------------- mixture
@dataclass
class GaussianMixture:
    """A full-covariance Gaussian mixture.

    Attributes:
        weights: ``(k,)`` mixing weights (sum 1).
        means: ``(k, d)`` component means.
        covs: ``(k, d, d)`` component covariances.
    """

    weights: FloatArray
    means: FloatArray
    covs: FloatArray

    @property
    def n_components(self) -> int:
        """Number of components."""
        return int(len(self.weights))

    def log_prob(self, x: FloatArray) -> FloatArray:
        """Log density at the rows of ``x``."""
        return _logsumexp(self._log_joint(np.atleast_2d(x)), axis=1)

    def _log_joint(self, x: FloatArray) -> FloatArray:
        """``(n, k)`` log of weight × component density."""
        n, d = x.shape
        out = np.empty((n, self.n_components))
        for j in range(self.n_components):
            chol = np.linalg.cholesky(self.covs[j])
            z = np.linalg.solve(chol, (x - self.means[j]).T)
            half_logdet = float(np.log(np.diag(chol)).sum())
            out[:, j] = math.log(self.weights[j]) - 0.5 * (z * z).sum(axis=0) - half_logdet - 0.5 * d * _LOG_2PI
        return out

    def sample(self, rng: np.random.Generator, size: int = 1) -> FloatArray:
        """``(size, d)`` samples."""
        comp = rng.choice(self.n_components, size=size, p=self.weights)
        z = rng.standard_normal((size, self.means.shape[1]))
        chols = np.linalg.cholesky(self.covs)
        return self.means[comp] + np.einsum("nij,nj->ni", chols[comp], z)

    def n_parameters(self) -> int:
        """Free parameters (for BIC)."""
        k, d = self.means.shape
        return (k - 1) + k * d + k * d * (d + 1) // 2


def fit_gmm(
    x: FloatArray,
    n_components: int,
    rng: np.random.Generator,
    max_iter: int = 200,
    tol: float = 1e-6,
    reg_covar: float = 1e-4,
) -> tuple[GaussianMixture, float]:
    """Fit a Gaussian mixture by EM from a k-means++ initialisation.

    Args:
        x: ``(n, d)`` data.
        n_components: Number of components (at most ``n``).
        rng: Random generator (initialisation).
        max_iter: EM iteration cap.
        tol: Stop when the mean log-likelihood improves less than this.
        reg_covar: Added to covariance diagonals (keeps components from collapsing onto a path).

    Returns:
        The mixture and its mean log-likelihood per point.
    """
    x = np.atleast_2d(np.asarray(x, dtype=float))
    n, d = x.shape
    k = int(min(n_components, n))
    if k < 1:
        raise ConfigError("fit_gmm needs at least one data point")
    # k-means++ seeding, then responsibilities from the nearest centre
    centres = [x[int(rng.integers(n))]]
    for _ in range(1, k):
        d2 = np.min(((x[:, None, :] - np.asarray(centres)[None]) ** 2).sum(axis=2), axis=1)
        total = float(d2.sum())
        idx = int(rng.integers(n)) if total <= 0 else int(rng.choice(n, p=d2 / total))
        centres.append(x[idx])
    nearest = np.argmin(((x[:, None, :] - np.asarray(centres)[None]) ** 2).sum(axis=2), axis=1)
    resp = np.zeros((n, k))
    resp[np.arange(n), nearest] = 1.0
    gmm = _m_step(x, resp, reg_covar)
    prev = -math.inf
    ll = prev
    for _ in range(max_iter):
        log_joint = gmm._log_joint(x)
        log_norm = _logsumexp(log_joint, axis=1)
        ll = float(log_norm.mean())
        resp = np.exp(log_joint - log_norm[:, None])
        gmm = _m_step(x, resp, reg_covar)
        if ll - prev < tol:
            break
        prev = ll
    return gmm, float(gmm.log_prob(x).mean())


def fit_gmm_bic(
    x: FloatArray, max_components: int, rng: np.random.Generator, reg_covar: float = 1e-4
) -> GaussianMixture:
    """The mixture with 1..``max_components`` components that minimises BIC."""
    x = np.atleast_2d(np.asarray(x, dtype=float))
    best, best_bic = None, math.inf
    for k in range(1, int(min(max_components, len(x))) + 1):
        gmm, ll = fit_gmm(x, k, rng, reg_covar=reg_covar)
        bic = -2.0 * ll * len(x) + gmm.n_parameters() * math.log(len(x))
        if bic < best_bic:
            best, best_bic = gmm, bic
    assert best is not None
    return best


def _m_step(x: FloatArray, resp: FloatArray, reg_covar: float) -> GaussianMixture:
    nk = resp.sum(axis=0) + 1e-10
    means = resp.T @ x / nk[:, None]
    covs = np.empty((len(nk), x.shape[1], x.shape[1]))
    for j in range(len(nk)):
        c = x - means[j]
        covs[j] = (resp[:, j, None] * c).T @ c / nk[j] + reg_covar * np.eye(x.shape[1])
    return GaussianMixture(nk / nk.sum(), means, covs)


def _logsumexp(a: FloatArray, axis: int) -> FloatArray:
    m = np.max(a, axis=axis, keepdims=True)
    return np.squeeze(m, axis=axis) + np.log(np.exp(a - m).sum(axis=axis))


# ---------------------------------------------------------------------------------------------- model
@dataclass
class SamplerModel:
    """Per-region waypoint mixtures in the query-normalized frame.

    Attributes:
        mixtures: Region key (``"1"``, ``"2"``, …, and :data:`POOLED`) → mixture.
        shoulders: Region key → bounds centre of the region's task space (identifies the region).
        up: World up axis used for the frames.
        metadata: JSON-friendly provenance (training queries, seeds, planner, versions).
    """

    mixtures: dict[str, GaussianMixture]
    shoulders: dict[str, FloatArray]
    up: FloatArray = field(default_factory=lambda: np.asarray(WORLD_UP, dtype=float))
    metadata: dict[str, Any] = field(default_factory=dict)

    def region_of(self, lower: FloatArray, upper: FloatArray) -> str:
        """The region key whose task-space bounds centre matches, else :data:`POOLED`."""
        centre = 0.5 * (np.asarray(lower, dtype=float) + np.asarray(upper, dtype=float))
        for key, c in self.shoulders.items():
            if c.shape == centre.shape and np.linalg.norm(c - centre) < REGION_TOLERANCE:
                return key
        return POOLED

    def mixture(self, region: str | int | None) -> GaussianMixture:
        """The mixture of ``region`` (``None``/unknown: the pooled one)."""
        return self.mixtures.get(str(region), self.mixtures[POOLED]) if region is not None else self.mixtures[POOLED]

    def sample(
        self, start: State, goal: State, rng: np.random.Generator, region: str | int | None = None, size: int = 1
    ) -> FloatArray:
        """``(size, 3)`` world-frame waypoint samples for the query ``start``→``goal``."""
        u = self.mixture(region).sample(rng, size)
        return from_frame(u, start, goal, self.up)

    # -------------------------------------------------------------------------------- io
    def _arrays(self) -> dict[str, np.ndarray]:
        arrays: dict[str, np.ndarray] = {
            "format": np.array(FORMAT),
            "up": np.asarray(self.up, dtype=float),
            "metadata": np.array(json.dumps(self.metadata, sort_keys=True)),
            "regions": np.array(sorted(self.mixtures)),
            "shoulder_regions": np.array(sorted(self.shoulders)),
        }
        for key in sorted(self.mixtures):
            g = self.mixtures[key]
            arrays[f"weights_{key}"] = np.asarray(g.weights, dtype=float)
            arrays[f"means_{key}"] = np.asarray(g.means, dtype=float)
            arrays[f"covs_{key}"] = np.asarray(g.covs, dtype=float)
        for key in sorted(self.shoulders):
            arrays[f"shoulder_{key}"] = np.asarray(self.shoulders[key], dtype=float)
        return arrays

    @property
    def content_hash(self) -> str:
        """SHA-256 over every stored array (name, dtype, shape, bytes) in name order."""
        return content_hash(self._arrays())

    def save(self, path: str | Path) -> str:
        """Write the model as ``.npz`` (with its content hash); returns the hash."""
        arrays = self._arrays()
        digest = content_hash(arrays)
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("wb") as fh:
            np.savez_compressed(fh, sha256=np.array(digest), **arrays)
        return digest

    @classmethod
    def load(cls, path: str | Path) -> SamplerModel:
        """Read a model written by :meth:`save`, checking its format and content hash.

        Raises:
            AssetError: The file is missing, not a model, or its hash does not match its content.
        """
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, ValueError) as err:
            raise AssetError(f"learned-sampler model unreadable at {path}: {err}") from err
        stored = str(arrays.pop("sha256", ""))
        if str(arrays.get("format", "")) != FORMAT:
            raise AssetError(f"{path} is not a {FORMAT} model")
        actual = content_hash(arrays)
        if stored != actual:
            raise AssetError(f"model {path} is corrupt: sha256 {actual[:12]}… does not match stored {stored[:12]}…")
        mixtures = {
            str(k): GaussianMixture(arrays[f"weights_{k}"], arrays[f"means_{k}"], arrays[f"covs_{k}"])
            for k in arrays["regions"]
        }
        shoulders = {str(k): arrays[f"shoulder_{k}"] for k in arrays["shoulder_regions"]}
        if POOLED not in mixtures:
            raise AssetError(f"model {path} has no pooled mixture {POOLED!r}")
        return cls(mixtures, shoulders, arrays["up"], json.loads(str(arrays["metadata"])))


def content_hash(arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 of named arrays: name, dtype, shape and C-order bytes of each, in name order."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def fit_sampler_model(
    paths: dict[str, list[tuple[FloatArray, FloatArray, FloatArray]]],
    shoulders: dict[str, FloatArray],
    rng: np.random.Generator,
    max_components: int = 8,
    spacing: float = 0.05,
    reg_covar: float = 1e-3,
    metadata: dict[str, Any] | None = None,
    up: FloatArray = WORLD_UP,
) -> SamplerModel:
    """Fit the per-region and pooled mixtures to successful paths.

    Args:
        paths: Region key → list of ``(start, goal, path)`` with ``path`` an ``(m, 3)`` world-frame polyline.
        shoulders: Region key → bounds centre of the region's task space.
        rng: Random generator (EM initialisation).
        max_components: Largest mixture size tried (BIC picks).
        spacing: Resampling step along a path in normalized units (fractions of ‖goal − start‖).
        reg_covar: Covariance regularisation (normalized units²).
        metadata: Provenance stored with the model.
        up: World up axis.

    Raises:
        ConfigError: No paths at all.
    """
    per_region: dict[str, FloatArray] = {}
    for key, items in paths.items():
        pts = [resample_path(to_frame(p, s, g, up), spacing) for s, g, p in items]
        if pts:
            per_region[str(key)] = np.concatenate(pts)
    if not per_region:
        raise ConfigError("no successful paths to fit the learned sampler to")
    mixtures = {k: fit_gmm_bic(x, max_components, rng, reg_covar) for k, x in sorted(per_region.items())}
    mixtures[POOLED] = fit_gmm_bic(
        np.concatenate([per_region[k] for k in sorted(per_region)]), max_components, rng, reg_covar
    )
    meta = dict(metadata or {})
    meta["n_points"] = {k: int(len(v)) for k, v in sorted(per_region.items())}
    return SamplerModel(
        mixtures, {str(k): np.asarray(v, dtype=float) for k, v in shoulders.items()}, np.asarray(up, dtype=float), meta
    )
