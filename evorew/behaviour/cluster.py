"""Clustering of episode features: scaling, optional PCA and a clusterer with a chosen k.

The number of clusters is chosen by a stated criterion: the lowest BIC for a Gaussian mixture
(k = 1 .. k_max, stopping :data:`BIC_PATIENCE` k past the best), the highest silhouette
for k-means (k = 2 .. k_max; one cluster when the best
silhouette is below :data:`MIN_SILHOUETTE`), and HDBSCAN's own density criterion (points it calls
noise get cluster -1).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Any

import numpy as np
import pandas as pd
from sklearn.cluster import HDBSCAN, KMeans
from sklearn.decomposition import PCA
from sklearn.exceptions import ConvergenceWarning
from sklearn.metrics import silhouette_score
from sklearn.mixture import GaussianMixture
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import FunctionTransformer, RobustScaler, StandardScaler

#: Features the clusterer sees: the interpretable columns of ``features`` that describe what
#: happens to the liquid, how fast, and how the glass moves while pouring (counts of flow
#: bursts and peak flows are left out: with a few dozen particles they are mostly noise).
CLUSTER_FEATURES = (
    "mass_fraction",
    "poured_fraction",
    "container_fraction",
    "spilled_fraction",
    "rim_fraction",
    "far_spill_fraction",
    "time_to_target",
    "pour_onset",
    "mean_flow",
    "flow_cv",
    "path_length",
    "shake_rms",
    "shake_share",
    "twist",
    "pour_offset_ratio",
    "mean_effort",
)
#: Weights of the scaled features (missing ones weigh 1), unless :func:`fit_clusters` gets
#: ``weights``. Empty: every scaled feature weighs 1 (weighting the features the naming rules
#: read made the zoo's labels worse: BENCHMARKS.md, "Where the labeller's constants come from").
FEATURE_WEIGHTS: dict[str, float] = {}
#: What an undefined (NaN) feature means for clustering: a fixed value, or "duration" for the
#: episode's duration (never reaching the target or never pouring counts as "at the very end").
FILL: dict[str, Any] = {
    "time_to_target": "duration",
    "pour_onset": "duration",
    "rim_fraction": 0.0,
    "mean_flow": 0.0,
    "peak_flow": 0.0,
    "flow_cv": 0.0,
    "flow_bursts": 0.0,
    "spread_ratio": 0.0,
    "pour_offset_ratio": 0.0,
}
METHODS = ("gmm", "kmeans", "hdbscan")
#: Default largest k tried when choosing the number of clusters.
K_MAX = 10
#: k-means falls back to one cluster when no k reaches this silhouette.
MIN_SILHOUETTE = 0.25
#: GMM restarts per k (more restarts make the BIC choice stable across seeds).
GMM_N_INIT = 30
#: The BIC search over k stops once this many k in a row did not improve on the best BIC.
BIC_PATIENCE = 3
#: Variance floor of the mixture components, in scaled units (std 0.17 of the whole table): keeps
#: features that are exactly constant within a cluster from dominating the likelihood.
GMM_REG_COVAR = 3e-2


def feature_matrix(df: pd.DataFrame, columns: tuple[str, ...] = CLUSTER_FEATURES) -> np.ndarray:
    """[N, F] float matrix of ``columns`` with NaNs filled per :data:`FILL` (other NaNs: 0)."""
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise KeyError(f"feature table lacks columns {missing}; build it with features(records)")
    out = df[list(columns)].astype(float).copy()
    for c, v in FILL.items():
        if c in out:
            fill = df["duration"].astype(float) if v == "duration" else v
            out[c] = out[c].fillna(fill)
    return np.nan_to_num(out.to_numpy(dtype=float), nan=0.0)


@dataclasses.dataclass(frozen=True)
class Space:
    """The fitted map from [N, F] features to the clustering space, as plain arrays:
    ``z = ((x - center) / scale * weights) @ components.T - mean @ components.T`` (the last
    step only with PCA), the arithmetic of the scikit-learn pipeline it was fitted with.

    Attributes:
      center: [F] the scaler's centre (mean, or median for the robust scaler).
      scale: [F] the scaler's scale (std, or IQR; 1 where the feature is constant).
      weights: [F] feature weights applied after scaling.
      pca_mean: [F] the PCA's mean, or an empty array without PCA.
      pca_components: [D, F] the PCA's components, or an empty array without PCA.
    """

    center: np.ndarray
    scale: np.ndarray
    weights: np.ndarray
    pca_mean: np.ndarray
    pca_components: np.ndarray

    @classmethod
    def of(cls, pipeline: Pipeline) -> Space:
        """The arrays of a fitted :func:`_make_transform` pipeline."""
        scaler, pca = pipeline.named_steps["scale"], pipeline.named_steps.get("pca")
        center = scaler.mean_ if isinstance(scaler, StandardScaler) else scaler.center_
        weights = pipeline.named_steps["weigh"].kw_args["weights"]
        empty = np.zeros(0)
        return cls(
            np.asarray(center, float),
            np.asarray(scaler.scale_, float),
            np.asarray(weights, float),
            empty if pca is None else np.asarray(pca.mean_, float),
            empty if pca is None else np.asarray(pca.components_, float),
        )

    def transform(self, x: np.ndarray) -> np.ndarray:
        """[N, D] clustering-space coordinates of a [N, F] feature matrix."""
        z = (np.asarray(x, float) - self.center) / self.scale * self.weights
        if self.pca_components.size:
            c = self.pca_components
            z = z @ c.T - self.pca_mean.reshape(1, -1) @ c.T
        return z


@dataclasses.dataclass(frozen=True)
class ClusterFit:
    """A fitted clustering, held as plain arrays (it is saved without pickling).

    Attributes:
      method: one of :data:`METHODS`.
      columns: feature columns, in matrix order.
      space: the fitted scaler (+ PCA) mapping [N, F] features to the clustering space.
      params: the clusterer's parameters in that space, by which new rows are assigned: for
        ``gmm`` ``weights`` [K], ``means`` [K, D] and ``precisions_cholesky`` [K, D] (diagonal
        covariances), for ``kmeans`` ``centers`` [K, D]; empty for ``hdbscan`` and for a fit on
        fewer than 2 rows (new rows go to the nearest of :attr:`centres`).
      labels: [N] cluster index per fitted row (-1: HDBSCAN noise).
      k: number of clusters (noise excluded).
      scores: criterion per k tried ({k: BIC} for gmm, {k: silhouette} for kmeans, {} otherwise).
      centres: [k, D] cluster means in the clustering space (used to assign HDBSCAN newcomers).
      mapping: the clusterer's own label -> cluster index (clusters are numbered 0, 1, ... in order
        of first appearance; mixture components that got no row are not in it).
    """

    method: str
    columns: tuple[str, ...]
    space: Space
    params: dict[str, np.ndarray]
    labels: np.ndarray
    k: int
    scores: dict[int, float]
    centres: np.ndarray
    mapping: dict[int, int]

    def embed(self, df: pd.DataFrame) -> np.ndarray:
        """[N, D] clustering-space coordinates of the rows of a feature table."""
        return self.space.transform(feature_matrix(df, self.columns))

    def predict(self, df: pd.DataFrame) -> np.ndarray:
        """[N] cluster of each row of a feature table (HDBSCAN: nearest cluster centre)."""
        if len(df) == 0:
            return np.zeros(0, dtype=int)
        z = self.embed(df)
        if len(self.centres) == 0:
            return np.full(len(z), -1)
        nearest = np.argmin(np.linalg.norm(z[:, None, :] - self.centres[None], axis=-1), axis=1)
        if self.method == "hdbscan" or not self.params:
            return nearest.astype(int)
        raw = _assign(self.method, self.params, z)
        pairs = zip(raw, nearest, strict=True)
        return np.array([self.mapping.get(int(r), int(c)) for r, c in pairs], dtype=int)


def gmm_log_prob(z: np.ndarray, params: dict[str, np.ndarray]) -> np.ndarray:
    """[N, K] weighted log density of each diagonal-covariance mixture component at ``z``
    [N, D] (the computation of scikit-learn's ``GaussianMixture.predict``)."""
    prec_chol, means = params["precisions_cholesky"], params["means"]
    log_det = np.sum(np.log(prec_chol), axis=1)
    precisions = prec_chol**2
    log_prob = (
        np.sum(means**2 * precisions, axis=1)
        - 2.0 * (z @ (means * precisions).T)
        + (z**2 @ precisions.T)
    )
    n_features = z.shape[1]
    return (
        -0.5 * (n_features * math.log(2 * math.pi) + log_prob) + log_det + np.log(params["weights"])
    )


def _assign(method: str, params: dict[str, np.ndarray], z: np.ndarray) -> np.ndarray:
    """[N] the clusterer's own label of each row of ``z``: the most likely mixture component
    (gmm) or the nearest centre (kmeans)."""
    if method == "gmm":
        return np.argmax(gmm_log_prob(z, params), axis=1)
    d = ((z[:, None, :] - params["centers"][None]) ** 2).sum(-1)
    return np.argmin(d, axis=1)


def _weigh(x: np.ndarray, weights: np.ndarray) -> np.ndarray:
    return x * weights


def _make_transform(scaler: str, pca: float | int | None, n: int, weights: np.ndarray) -> Pipeline:
    if scaler not in ("standard", "robust"):
        raise ValueError(f"scaler must be 'standard' or 'robust', got {scaler!r}")
    steps: list[tuple[str, Any]] = [
        ("scale", StandardScaler() if scaler == "standard" else RobustScaler()),
        ("weigh", FunctionTransformer(_weigh, kw_args={"weights": weights})),
    ]
    if pca is not None and n > 1:
        steps.append(("pca", PCA(n_components=pca, svd_solver="full")))
    return Pipeline(steps)


Fitted = tuple[np.ndarray, dict[str, np.ndarray], dict[int, float]]


def _fit_gmm(z: np.ndarray, k: int | None, k_hi: int, seed: int) -> Fitted:
    """(labels, parameters, BIC per k): the mixture of lowest BIC over k = 1 .. ``k_hi``
    (stopping :data:`BIC_PATIENCE` k past the best), or with ``k`` components."""
    n = len(z)
    ks = [min(k, n)] if k is not None else list(range(1, k_hi + 1))
    fits, scores = {}, {}
    for kk in ks:
        g = GaussianMixture(
            kk,
            covariance_type="diag",
            n_init=GMM_N_INIT,
            random_state=seed,
            reg_covar=GMM_REG_COVAR,
        ).fit(z)
        fits[kk], scores[kk] = g, float(g.bic(z))
        if kk - min(scores, key=scores.get) >= BIC_PATIENCE:
            break  # BIC rose for BIC_PATIENCE k in a row: past the minimum
    g = fits[min(scores, key=scores.get)]
    params = {
        "weights": np.asarray(g.weights_, float),
        "means": np.asarray(g.means_, float),
        "precisions_cholesky": np.asarray(g.precisions_cholesky_, float),
    }
    return g.predict(z), params, scores


def _fit_kmeans(z: np.ndarray, k: int | None, k_hi: int, seed: int) -> Fitted:
    """(labels, parameters, silhouette per k): k-means of highest silhouette over
    k = 2 .. ``k_hi`` (one cluster below :data:`MIN_SILHOUETTE`), or with ``k`` clusters."""
    n = len(z)
    ks = [min(k, n)] if k is not None else list(range(2, min(k_hi, n - 1) + 1))
    fits, scores = {}, {}
    for kk in ks:
        km = KMeans(kk, n_init=10, random_state=seed).fit(z)
        fits[kk] = km
        if len(set(km.labels_)) > 1:
            scores[kk] = float(silhouette_score(z, km.labels_))
    if k is not None:
        km = fits[ks[0]]
    elif scores and max(scores.values()) >= MIN_SILHOUETTE:
        km = fits[max(scores, key=scores.get)]
    else:
        km = KMeans(1, n_init=1, random_state=seed).fit(z)
    return km.labels_, {"centers": np.asarray(km.cluster_centers_, float)}, scores


def _fit_hdbscan(z: np.ndarray, min_cluster_size: int | None) -> Fitted:
    """(labels, no parameters, no scores) of HDBSCAN (all noise: one cluster)."""
    n = len(z)
    size = min_cluster_size or max(2, n // 20)
    labels = HDBSCAN(min_cluster_size=min(size, n), copy=True).fit(z).labels_
    if np.all(labels < 0):  # all noise: one cluster is the honest answer
        labels = np.zeros(n, dtype=int)
    return labels, {}, {}


def fit_clusters(
    df: pd.DataFrame,
    method: str = "gmm",
    k: int | None = None,
    seed: int = 0,
    scaler: str = "standard",
    pca: float | int | None = None,
    k_max: int = K_MAX,
    min_cluster_size: int | None = None,
    columns: tuple[str, ...] = CLUSTER_FEATURES,
    weights: dict[str, float] | None = None,
) -> ClusterFit:
    """Fit the pipeline to a feature table (one row per episode).

    ``k`` fixes the number of clusters (gmm/kmeans); ``None`` chooses it by the method's criterion
    over 1..``k_max`` (capped by the number of distinct rows). ``pca`` is passed to
    ``sklearn.decomposition.PCA(n_components=...)`` (e.g. 0.95 keeps 95% of the variance).
    ``min_cluster_size`` is HDBSCAN's (default max(2, N // 20)). ``weights`` multiply the scaled
    features (default :data:`FEATURE_WEIGHTS`). Fewer than 2 rows give one cluster.
    """
    if method not in METHODS:
        raise ValueError(f"unknown clustering method {method!r}; choose from {METHODS}")
    if k is not None and k < 1:
        raise ValueError(f"k must be >= 1 or None, got {k}")
    x = feature_matrix(df, columns)
    n = len(x)
    if n == 0:
        raise ValueError("cannot cluster an empty feature table (no episodes left to label)")
    w = np.array([(FEATURE_WEIGHTS if weights is None else weights).get(c, 1.0) for c in columns])
    transform = _make_transform(scaler, pca if n > 2 else None, n, w)
    z = transform.fit_transform(x)
    distinct = len(np.unique(np.round(z, 9), axis=0))
    k_hi = max(1, min(k_max, distinct))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        if n < 2:  # one episode is one cluster, whatever the method
            labels, params, scores = np.zeros(n, dtype=int), {}, {}
        elif method == "gmm":
            labels, params, scores = _fit_gmm(z, k, k_hi, seed)
        elif method == "kmeans":
            labels, params, scores = _fit_kmeans(z, k, k_hi, seed)
        else:
            labels, params, scores = _fit_hdbscan(z, min_cluster_size)
    raw = np.asarray(labels, dtype=int)
    mapping = {old: new for new, old in enumerate(dict.fromkeys(int(v) for v in raw if v >= 0))}
    labels = np.array([mapping.get(int(v), -1) for v in raw], dtype=int)
    centres = np.array([z[labels == c].mean(0) for c in range(len(mapping))])
    centres = centres.reshape(len(mapping), z.shape[1])
    space = Space.of(transform)
    return ClusterFit(
        method, tuple(columns), space, params, labels, len(mapping), scores, centres, mapping
    )


def cluster(
    features_df: pd.DataFrame, method: str = "gmm", k: int | None = None, seed: int = 0, **kwargs
) -> pd.DataFrame:
    """A copy of ``features_df`` with a ``cluster`` column (int, -1 = HDBSCAN noise).

    Keyword arguments go to :func:`fit_clusters` (scaler, pca, k_max, min_cluster_size)."""
    out = features_df.copy()
    out["cluster"] = fit_clusters(features_df, method, k, seed, **kwargs).labels
    return out
