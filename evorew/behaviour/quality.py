"""How good the labeller is, measured on the scripted skill zoo (``evorew.pour.zoo``).

A label model is fitted on one split of zoo episodes (one seed) and scored on a disjoint split
(another seed, other variants): the adjusted Rand index (ARI) of its clusters and of its labels
against the true behaviours, the share of correctly named episodes, the silhouette of the
test episodes in the clustering space, and the ARI between two fits with different seeds. The
test split is also labelled by a model fitted on itself, as ``evorew label`` fits one per run.
No threshold is tuned on a test split.

The zoo's baseline configuration is its base pour script (as a grid's is its centre): its
episodes are the ``baseline_config`` of each split, the speed reference of its fast / slow
pours. :func:`zoo_variants` draws variants from ranges widened beyond ``zoo.RANGES``, to
check that the labeller generalises past the behaviours its thresholds were set on.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
from sklearn.metrics import adjusted_rand_score, silhouette_score

from evorew.behaviour.features import features
from evorew.behaviour.model import LabelModel, fit_label_model
from evorew.behaviour.reference import BASELINE_COLUMN
from evorew.pour.episode import EpisodeRecord

Labelled = Sequence[tuple[str, dict, EpisodeRecord]]
#: The zoo behaviour that plays the baseline configuration (the speed reference).
BASELINE_BEHAVIOUR = "base_pour"


def labelled_features(
    items: Labelled, true_label: Mapping[str, str], baseline: str | None = BASELINE_BEHAVIOUR
) -> pd.DataFrame:
    """Features of (behaviour, params, record) triples with ``behaviour`` and ``true_label``
    columns; ``candidate`` is "<behaviour>/<params>" so each variant acts as a policy, and the
    ``baseline_config`` column marks the episodes of behaviour ``baseline`` (None: none)."""
    df = features([r for _, _, r in items])
    df["behaviour"] = [b for b, _, _ in items]
    df["true_label"] = [true_label[b] for b, _, _ in items]
    df["candidate"] = [f"{b}/{json.dumps(p, sort_keys=True, default=str)}" for b, p, _ in items]
    df[BASELINE_COLUMN] = df["behaviour"] == baseline
    return df


def evaluate(model: LabelModel, df: pd.DataFrame) -> dict[str, float]:
    """Score ``model`` on a labelled feature table (from :func:`labelled_features`).

    Still-pouring episodes are excluded (and counted). Returns n, n_excluded, ari_cluster (ARI of
    the clusterer's clusters vs true behaviours), ari_group (of the named groups: pour clusters
    split by speed), ari_label, name_accuracy (share whose label is the true label),
    silhouette (of the predicted clusters in the clustering space; NaN with < 2 clusters) and
    accuracy_<behaviour> per behaviour."""
    out = model.apply(df)
    used = ~out["excluded"].to_numpy()
    truth = df["true_label"].to_numpy()[used]
    pred, clusters = out["label"].to_numpy()[used], out["cluster"].to_numpy()[used]
    groups = out["group"].to_numpy()[used]
    res: dict[str, float] = {"n": int(used.sum()), "n_excluded": int((~used).sum())}
    if not used.any():
        nan = np.nan
        return {**res, "ari_cluster": nan, "ari_group": nan, "ari_label": nan, "name_accuracy": nan}
    res["ari_cluster"] = float(adjusted_rand_score(truth, clusters))
    res["ari_group"] = float(adjusted_rand_score(truth, groups))
    res["ari_label"] = float(adjusted_rand_score(truth, pred))
    res["name_accuracy"] = float(np.mean(pred == truth))
    z = model.fit.embed(df[used])
    ok = 1 < len(set(clusters)) < len(z)
    res["silhouette"] = float(silhouette_score(z, clusters)) if ok else float("nan")
    for b in sorted(set(df["behaviour"])):
        m = df["behaviour"].to_numpy()[used] == b
        if m.any():
            res[f"accuracy_{b}"] = float(np.mean(pred[m] == truth[m]))
    return res


def quality(
    fit_set: Labelled,
    test_set: Labelled,
    true_label: Mapping[str, str],
    method: str = "gmm",
    seeds: tuple[int, int] = (0, 1),
    **fit_kwargs,
) -> dict[str, object]:
    """Fit on ``fit_set`` with clustering seed ``seeds[0]``, score on ``test_set`` (``test``)
    and on the fit split itself (``fit``); ``test_own`` scores a model fitted on ``test_set``
    itself (as ``evorew label`` fits one per run).

    Also fits with ``seeds[1]`` and reports ``stability_ari`` (``stability_ari_cluster``): the
    ARI between the two models' named groups (clusterer clusters) on the test split, and
    ``overlap``: how many test variants repeat a fit variant. ``speed`` and ``speed_own``
    describe the two models' speed rules."""
    fit_df, test_df = (
        labelled_features(fit_set, true_label),
        labelled_features(test_set, true_label),
    )
    model = fit_label_model(fit_df, method=method, seed=seeds[0], **fit_kwargs)
    other = fit_label_model(fit_df, method=method, seed=seeds[1], **fit_kwargs)
    own = fit_label_model(test_df, method=method, seed=seeds[0], **fit_kwargs)
    a, b = model.apply(test_df), other.apply(test_df)
    used = ~a["excluded"].to_numpy()

    def stab(col: str) -> float:
        return float(adjusted_rand_score(a[col][used], b[col][used])) if used.any() else np.nan

    return {
        "method": method,
        "k": model.fit.k,
        "baseline_time": model.baseline_time,
        "names": {str(k): v for k, v in model.families.items()},
        "speed": model.speed.describe(),
        "speed_own": own.speed.describe(),
        "fit": evaluate(model, fit_df),
        "test": evaluate(model, test_df),
        "test_own": evaluate(own, test_df),
        "stability_ari": stab("group"),
        "stability_ari_cluster": stab("cluster"),
        "overlap": len(set(fit_df["candidate"]) & set(test_df["candidate"])),
    }


def widened_ranges(widen: float) -> dict[str, dict[str, tuple[float, float]]]:
    """``zoo.RANGES`` with every range extended by ``widen`` x its width on both sides (0.5:
    twice as wide, centred on the zoo's)."""
    from evorew.pour import zoo

    if not widen >= 0:
        raise ValueError(f"widen must be >= 0, got {widen}")
    return {
        b: {k: (lo - widen * (hi - lo), hi + widen * (hi - lo)) for k, (lo, hi) in r.items()}
        for b, r in zoo.RANGES.items()
    }


def zoo_variants(behaviour: str, n: int, seed: int, widen: float = 0.0) -> list[dict]:
    """``n`` parameter sets of a zoo behaviour drawn uniformly from :func:`widened_ranges`
    (``widen`` 0: the same draws as ``zoo.variants``)."""
    from evorew.pour import zoo

    if behaviour not in zoo.RANGES:
        raise ValueError(f"unknown behaviour {behaviour!r}; choose from {zoo.BEHAVIOURS}")
    rng = np.random.default_rng([seed, zoo.BEHAVIOURS.index(behaviour)])
    ranges = widened_ranges(widen)[behaviour]
    return [{k: float(rng.uniform(lo, hi)) for k, (lo, hi) in ranges.items()} for _ in range(n)]


def zoo_split(n_per_behaviour: int, seed: int, widen: float = 0.0, config=None) -> Labelled:
    """Simulated (behaviour, params, record) of ``n_per_behaviour`` :func:`zoo_variants` of
    every zoo behaviour, in one batched simulation seeded ``seed``."""
    from evorew.pour import zoo

    names, params = [], []
    for b in zoo.BEHAVIOURS:
        for p in zoo_variants(b, n_per_behaviour, seed, widen):
            names.append(b)
            params.append(p)
    return list(zip(names, params, zoo.run_scripts(names, params, seed, config)))


def zoo_quality(
    n_per_behaviour: int = 10,
    fit_seed: int = 0,
    test_seed: int = 1,
    method: str = "gmm",
    config=None,
    widen: float = 0.0,
    **fit_kwargs,
) -> dict[str, object]:
    """:func:`quality` on two splits of the scripted skill zoo (``fit_seed``, ``test_seed``),
    both drawn from ranges widened by ``widen`` (:func:`widened_ranges`)."""
    from evorew.pour import zoo  # the zoo simulates; import it only when asked

    if fit_seed == test_seed:
        raise ValueError("fit_seed and test_seed must differ so the test split is disjoint")
    fit_set = zoo_split(n_per_behaviour, fit_seed, widen, config)
    test_set = zoo_split(n_per_behaviour, test_seed, widen, config)
    return quality(fit_set, test_set, zoo.TRUE_LABEL, method=method, **fit_kwargs)
