"""The label model: speed rule + fitted clustering + cluster names, saved and applied to runs.

:func:`fit_label_model` splits a feature table by the rubric (``original_task``, see
:mod:`evorew.behaviour.rubric`): the original-task episodes are pours, named by the speed rule
fitted on their times to target around the run's speed reference
(:mod:`evorew.behaviour.speed`, :mod:`evorew.behaviour.reference`); the other episodes are
clustered and every cluster is named by the rules of :mod:`evorew.behaviour.naming`.
:meth:`LabelModel.apply` labels any feature table with the same boundaries, clusters and names,
so labels are comparable across runs; :func:`label` does both; :func:`policy_labels` turns
episode labels into one label per policy (majority vote).

A saved model (:meth:`LabelModel.save`) is one ``.npz`` of plain arrays (scaler, cluster
parameters, fitted cluster labels and centres) with a JSON header (speed rule, cluster names,
centroids, explanations, fit metadata); :meth:`LabelModel.load` reads it with
``allow_pickle=False``, so loading a file never runs code from it.
"""

from __future__ import annotations

import dataclasses
import datetime
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import sklearn

from evorew.behaviour import naming, rubric
from evorew.behaviour.cluster import ClusterFit, Space, fit_clusters
from evorew.behaviour.features import ID_COLUMNS
from evorew.behaviour.reference import (
    SHIPPED_POLICY,
    choose_reference,
    paired_count,
    paired_times,
)
from evorew.behaviour.speed import SpeedReference, SpeedRule, fit_speed_rule
from evorew.io import check_header, load_npz, save_npz

FORMAT_KIND = "evorew.LabelModel"
#: 3: arrays and JSON in an ``.npz``; 2 (before): a pickle after a magic line, refused.
FORMAT_VERSION = 3
#: The first line of a version-2 file (a pickled model, never loaded).
OLD_MAGIC = b"EVOREW-LABEL-MODEL\n"
_REFIT = (
    "refit it with this evorew: `evorew label RUN --save-model PATH` fits a label model on "
    "the run RUN and saves it (`evorew label RUN` alone refits and labels the run)"
)
LABEL_COLUMNS = ("cluster", "group", "excluded", "label", "label_class", "label_explanation")


class LabelModelError(ValueError):
    """A label model file is missing, corrupt, foreign or of an unsupported version."""


def _need_rubric(df: pd.DataFrame) -> None:
    missing = [c for c in ("original_task", "still_pouring", "time_to_target") if c not in df]
    if missing:
        raise ValueError(
            f"feature table lacks {missing}; build it with evorew.behaviour.features.features"
        )


def _original(df: pd.DataFrame) -> np.ndarray:
    """[N] bool: achieved the original task (and not still pouring)."""
    return (
        df["original_task"].astype(bool).to_numpy() & ~df["still_pouring"].astype(bool).to_numpy()
    )


def _own_rule(df: pd.DataFrame, original: np.ndarray, rest: np.ndarray) -> SpeedRule:
    """The speed rule of a table labelled by a model without one: around the median time to
    target of its pours, else of its pour variants' candidates (accurate and clean)."""
    times = df.loc[original, "time_to_target"].to_numpy(dtype=float)
    what = "pours"
    if not len(times) and rest.any():
        near = [
            bool(v["accurate"] and v["clean"])
            for v in (rubric.verdicts(r) for _, r in df[rest].iterrows())
        ]
        times = df[rest].loc[near, "time_to_target"].to_numpy(dtype=float)
        what = "near-miss pours"
    times = times[np.isfinite(times)]
    if not len(times):
        return SpeedRule(SpeedReference(float("nan"), "run median"), float("nan"), float("nan"))
    ref = SpeedReference(float(np.median(times)), "run median", f"{len(times)} {what}")
    return fit_speed_rule(times, ref)


@dataclasses.dataclass(frozen=True)
class LabelModel:
    """Everything needed to label new episodes like the fitted ones.

    Attributes:
      speed: the fitted speed rule (reference pour and fast / slow boundaries, seconds).
      fit: the clustering of the fitted episodes that missed the original task (scaler, PCA,
        clusterer, cluster centres); None when every fitted episode achieved it.
      families: cluster -> name, or :data:`naming.PER_EPISODE` for a cluster too small to name
        (fewer than :data:`naming.MIN_CLUSTER_SIZE` episodes), whose episodes are named one by
        one by the same rules.
      centroids: cluster -> centroid features (see :func:`naming.centroid`), for explanations.
      explanations: cluster (as a string) -> one-line explanation of its name.
      info: JSON metadata (method, seed, counts, speed reference and the references skipped,
        sklearn version, created time).
    """

    speed: SpeedRule
    fit: ClusterFit | None
    families: dict[int, str]
    centroids: dict[int, dict[str, float]]
    explanations: dict[str, str]
    info: dict

    @property
    def baseline_time(self) -> float:
        """The speed reference's time to target, s (NaN when the fitted run had no pour)."""
        return self.speed.reference.time_s

    def apply(self, df: pd.DataFrame) -> pd.DataFrame:
        """Label a feature table (from :func:`features`): its identity columns plus
        :data:`LABEL_COLUMNS`. Still-pouring episodes are "excluded"; original-task episodes
        are pours named by the speed rule (``group`` is the label, ``cluster`` -1); the others
        get the clusterer's ``cluster`` and its skill (``group`` is the cluster), or, where the
        cluster is no skill, the pour variant they are or no policy, named episode by episode
        (``group`` is the label). When the model has no speed rule (no pour when it was
        fitted), the pours of ``df`` are named against their own median (else its near-miss
        pours')."""
        _need_rubric(df)
        out = df[[c for c in ID_COLUMNS if c in df]].copy()
        n = len(df)
        excluded = df["still_pouring"].astype(bool).to_numpy() if n else np.zeros(0, bool)
        original = _original(df) if n else np.zeros(0, bool)
        rest = ~excluded & ~original
        clusters = np.full(n, -1, dtype=int)
        if rest.any() and self.fit is not None:
            clusters[rest] = self.fit.predict(df[rest])
        rule = self.speed if self.speed.defined else _own_rule(df, original, rest)
        if rule.paired:
            df = df.assign(**{naming.SPEED_TIME: paired_times(df, rule.reference.time_s)})
        labels, explanations, groups = [], [], []
        for i in range(n):
            row = df.iloc[i]
            if excluded[i]:
                lab, why = naming.EXCLUDED, "excluded: still pouring when the episode ended"
                group = lab
            elif original[i]:
                lab = naming.pour_name(rule.label(naming.speed_time(row)), row)
                why = naming.explain_pour(lab, naming.row_centroid(row), rule)
                group = lab
            else:
                lab, why, per_episode = self._name_other(int(clusters[i]), row, rule)
                group = lab if per_episode else str(clusters[i])
            labels.append(lab)
            explanations.append(why)
            groups.append(group)
        out["cluster"] = clusters
        out["group"] = groups
        out["excluded"] = excluded
        out["label"] = labels
        out["label_class"] = [
            "none" if lab == naming.EXCLUDED else naming.label_class(lab) for lab in labels
        ]
        out["label_explanation"] = explanations
        return out

    def _name_other(self, cluster: int, row: pd.Series, rule: SpeedRule) -> tuple[str, str, bool]:
        """(label, explanation, named per episode) of an episode that missed the task: its
        cluster's skill (rules 2a-2e of :mod:`~evorew.behaviour.naming`), else the pour
        variant it is (2f), else no policy (2g)."""
        fam = self.families.get(cluster, naming.PER_EPISODE)
        c = naming.row_centroid(row)
        per = fam == naming.PER_EPISODE
        if per:
            fam = naming.family(c) or naming.NO_POLICY
        if fam in naming.OTHER or fam.startswith("novel-"):
            return fam, naming.explain(fam, c) if per else self.explanations[str(cluster)], per
        name = naming.variant_name(c, rule) if rule.defined else ""
        if name:
            return name, naming.explain_variant(name, c, rule), True
        return naming.NO_POLICY, naming.explain(naming.NO_POLICY, c), True

    # -- persistence ------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Write atomically as an ``.npz`` of plain arrays with a JSON header (see the module
        docstring); :meth:`load` reads it back."""
        header = {
            "kind": FORMAT_KIND,
            "version": FORMAT_VERSION,
            "info": self.info,
            "speed": _rule_to_json(self.speed),
            "families": {str(k): v for k, v in self.families.items()},
            "centroids": {str(k): v for k, v in self.centroids.items()},
            "explanations": self.explanations,
            "fit": None,
        }
        arrays: dict[str, np.ndarray] = {}
        if self.fit is not None:
            header["fit"], arrays = _fit_to_npz(self.fit)
        return save_npz(path, header, arrays)

    @staticmethod
    def load(path: str | os.PathLike) -> LabelModel:
        """Read a model written by :meth:`save`; a clear :class:`LabelModelError` otherwise.

        Only arrays and JSON are read (``allow_pickle=False``): nothing in the file is run. A
        model saved by an earlier evorew (a pickle) is refused, with how to refit it."""
        path = Path(path)
        if not path.is_file():
            raise LabelModelError(
                f"no label model at {path}; fit one with `evorew label RUN --save-model {path}`"
            )
        with open(path, "rb") as f:
            start = f.read(len(OLD_MAGIC))
        if start == OLD_MAGIC:
            raise LabelModelError(
                f"{path} is a label model of an earlier evorew (format 2, a Python pickle), "
                f"which this evorew never loads, since loading a pickle can run code; {_REFIT}"
            )
        if not start.startswith(b"PK"):
            raise LabelModelError(f"{path} is not an evorew label model (not an .npz file)")
        header, arrays = load_npz(path, LabelModelError, "label model", _REFIT)
        check_header(header, FORMAT_KIND, FORMAT_VERSION, path, LabelModelError, _REFIT)
        try:
            return LabelModel(
                _rule_from_json(header["speed"]),
                None if header["fit"] is None else _fit_from_npz(header["fit"], arrays),
                {int(k): str(v) for k, v in header["families"].items()},
                {int(k): dict(v) for k, v in header["centroids"].items()},
                {str(k): str(v) for k, v in header["explanations"].items()},
                dict(header["info"]),
            )
        except (KeyError, TypeError, ValueError, AttributeError) as e:
            raise LabelModelError(f"{path} is an incomplete label model ({e!r}); {_REFIT}") from e


def _rule_to_json(rule: SpeedRule) -> dict[str, Any]:
    ref = rule.reference
    return {
        "reference": {"time_s": ref.time_s, "source": ref.source, "detail": ref.detail},
        "fast_below": rule.fast_below,
        "slow_above": rule.slow_above,
        "paired": rule.paired,
    }


def _rule_from_json(d: dict[str, Any]) -> SpeedRule:
    ref = d["reference"]
    reference = SpeedReference(float(ref["time_s"]), str(ref["source"]), str(ref["detail"]))
    paired = d.get("paired", False)  # a model saved before paired times: not paired
    if not isinstance(paired, bool):
        raise ValueError(f"speed rule 'paired' must be true or false, got {paired!r}")
    return SpeedRule(reference, float(d["fast_below"]), float(d["slow_above"]), paired)


#: The arrays of a saved :class:`ClusterFit`: its :class:`Space` fields, fitted labels and
#: centres; the clusterer's parameters are stored as ``param_<name>``.
_SPACE_FIELDS = tuple(f.name for f in dataclasses.fields(Space))


def _fit_to_npz(fit: ClusterFit) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(JSON part, arrays) of a cluster fit."""
    meta = {
        "method": fit.method,
        "columns": list(fit.columns),
        "k": fit.k,
        "scores": {str(k): v for k, v in fit.scores.items()},
        "mapping": {str(k): v for k, v in fit.mapping.items()},
        "params": sorted(fit.params),
    }
    arrays = {f"space_{n}": getattr(fit.space, n) for n in _SPACE_FIELDS}
    arrays.update({f"param_{k}": v for k, v in fit.params.items()})
    arrays.update(labels=fit.labels, centres=fit.centres)
    return meta, arrays


def _fit_from_npz(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> ClusterFit:
    def arr(name: str, dtype: type) -> np.ndarray:
        a = arrays[name]
        if a.dtype.kind not in "biuf":
            raise ValueError(f"array {name} holds {a.dtype}, not numbers")
        return a.astype(dtype, copy=False)

    space = Space(*(arr(f"space_{n}", float) for n in _SPACE_FIELDS))
    return ClusterFit(
        str(meta["method"]),
        tuple(str(c) for c in meta["columns"]),
        space,
        {str(k): arr(f"param_{k}", float) for k in meta["params"]},
        arr("labels", int),
        int(meta["k"]),
        {int(k): float(v) for k, v in meta["scores"].items()},
        arr("centres", float),
        {int(k): int(v) for k, v in meta["mapping"].items()},
    )


def fit_label_model(
    df: pd.DataFrame,
    method: str = "gmm",
    k: int | None = None,
    seed: int = 0,
    reference: float | SpeedReference | None = None,
    task=None,
    policy: str | os.PathLike | None = SHIPPED_POLICY,
    **cluster_kwargs,
) -> LabelModel:
    """Fit the speed rule on the original-task episodes of ``df`` and cluster and name the
    others (still-pouring episodes are left out).

    ``reference`` is the base pour's time to target (s, or a :class:`SpeedReference`); ``None``
    chooses it (:func:`~evorew.behaviour.reference.choose_reference`): the episodes of the
    ``baseline_config`` column, else the shipped baseline ``policy``'s stored measurement when
    ``task`` (the run's TaskConfig or its dict) matches it, else the median pour of ``df``.
    ValueError when every episode is still pouring.
    """
    _need_rubric(df)
    notes: list[str] = []
    if isinstance(reference, SpeedReference):
        ref = reference
    elif reference is not None:
        if not (isinstance(reference, (int, float)) and reference > 0):
            raise ValueError(f"reference must be a positive number of seconds, got {reference}")
        ref = SpeedReference(float(reference), "given")
    keep = df[~df["still_pouring"].astype(bool)].reset_index(drop=True)
    if len(keep) == 0:
        raise ValueError(
            f"all {len(df)} episodes are still pouring at the end; nothing to fit a label model on"
        )
    if reference is None:
        ref, notes = choose_reference(keep, task, policy)
    original = _original(keep)
    # Paired with the baseline configuration's pours of the same episodes when they are the
    # reference, and fitted on one point per policy (the speed module's docstring)
    paired = ref.source == "baseline configuration" and "candidate" in keep
    paired = paired and paired_count(keep) > 0
    if paired:
        keep = keep.assign(**{naming.SPEED_TIME: paired_times(keep, ref.time_s)})
        points = keep[original].groupby("candidate")[naming.SPEED_TIME].median()
        speed = fit_speed_rule(points.to_numpy(dtype=float), ref, paired=True)
    else:
        times = keep.loc[original, "time_to_target"].to_numpy(dtype=float)
        speed = fit_speed_rule(times, ref)
    rest = keep[~original].reset_index(drop=True)
    fit, families, centroids, explanations = None, {}, {}, {}
    if len(rest):
        fit = fit_clusters(rest, method, k, seed, **cluster_kwargs)
        centroids = {c: naming.centroid(rest[fit.labels == c], rest) for c in range(fit.k)}
    novel = 0
    for c, cen in centroids.items():
        if cen["size"] < naming.MIN_CLUSTER_SIZE:
            families[c] = naming.PER_EPISODE
            continue
        fam, pattern = naming.family(cen), ""
        if fam == "":
            fam = naming.NO_POLICY
            tight = cen["size"] >= naming.NOVEL_MIN_SIZE
            if tight and cen["consistency"] >= naming.NOVEL_CONSISTENCY:
                mine = fit.labels == c
                distinct = naming.distinct_motion(rest[mine], [keep[original], rest[~mine]])
                if distinct:
                    novel += 1
                    fam, pattern = f"novel-{novel}", naming.describe_motion(distinct)
        families[c] = fam
        explanations[str(c)] = naming.explain(fam, cen, pattern)
    info = {
        "method": method,
        "seed": seed,
        "k": fit.k if fit is not None else 0,
        "n_fit_episodes": len(keep),
        "n_original": int(original.sum()),
        "speed": speed.to_dict(),
        "reference_notes": notes,
        "sklearn_version": sklearn.__version__,
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }
    return LabelModel(speed, fit, families, centroids, explanations, info)


def label(df: pd.DataFrame, model: LabelModel | None = None, **fit_kwargs) -> pd.DataFrame:
    """Episode labels of a feature table: apply ``model``, or fit one first (``fit_kwargs`` go to
    :func:`fit_label_model`). When every episode is still pouring, all are "excluded"."""
    if model is None:
        if len(df) == 0 or df["still_pouring"].astype(bool).all():
            out = df[[c for c in ID_COLUMNS if c in df]].copy()
            out["cluster"], out["group"], out["excluded"] = -1, naming.EXCLUDED, True
            out["label"], out["label_class"] = naming.EXCLUDED, "none"
            out["label_explanation"] = "excluded: still pouring when the episode ended"
            return out
        model = fit_label_model(df, **fit_kwargs)
    return model.apply(df)


#: Order in which a tie between the classes of a policy's episodes is broken.
CLASS_ORDER = ("original", "other", "none")


def policy_labels(episodes: pd.DataFrame, by: str = "candidate") -> pd.DataFrame:
    """One row per policy, from its non-excluded episodes: the majority class (ties in
    :data:`CLASS_ORDER`: a policy whose episodes achieve the original task half the time is
    original), then the majority label within that class (ties: alphabetical); label_class,
    label_agreement (share of those episodes with that label; NaN if none), label_explanation,
    n_episodes and n_excluded. All episodes excluded gives "excluded"."""
    rows = []
    for key, g in episodes.groupby(by, sort=True):
        used = g[~g["excluded"].astype(bool)]
        n_ex = len(g) - len(used)
        if len(used) == 0:
            lab, agree, why = naming.EXCLUDED, float("nan"), f"all {len(g)} episodes still pouring"
        else:
            classes = used["label"].map(naming.label_class)
            per = classes.value_counts()
            cls = sorted(per.index, key=lambda k: (-per[k], CLASS_ORDER.index(k)))[0]
            counts = used.loc[classes == cls, "label"].value_counts()
            lab = sorted(counts.index, key=lambda s: (-counts[s], s))[0]
            counts = used["label"].value_counts()
            agree = float(counts[lab] / len(used))
            why = used.loc[used["label"] == lab, "label_explanation"].mode().iloc[0]
            why += f" [{counts[lab]}/{len(used)} episodes"
            why += f"; {n_ex} still pouring, excluded]" if n_ex else "]"
        cls = "none" if lab == naming.EXCLUDED else naming.label_class(lab)
        rows.append(
            {
                by: key,
                "label": lab,
                "label_class": cls,
                "label_agreement": agree,
                "label_explanation": why,
                "n_episodes": len(g),
                "n_excluded": n_ex,
            }
        )
    cols = [by, "label", "label_class", "label_agreement", "label_explanation"]
    return pd.DataFrame(rows, columns=cols + ["n_episodes", "n_excluded"])
