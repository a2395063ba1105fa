"""Labels of policies, not scripts: the shipped baseline, a flailing policy, the learnt grid."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from evorew.behaviour import naming, rubric
from evorew.behaviour.features import features
from evorew.behaviour.model import fit_label_model, label, policy_labels
from evorew.behaviour.quality import labelled_features, zoo_split
from evorew.behaviour.reference import SHIPPED_POLICY, load_shipped
from evorew.pour import zoo
from evorew.pour.config import TaskConfig
from evorew.pour.evaluate import evaluate
from tests.scripts import load_script

RESULTS = Path(__file__).resolve().parents[2] / "paper_repro" / "results"
#: The learnt grids of the paper_repro "quick" profile: on this task, and the first one, learnt
#: on the task before "Make the weights matter", whose near-misses (an underfill, a pour that
#: shakes, a dosed top-up) are the learnt cases the labeller is held to here.
LEARNT_GRIDS = ("quick", "quick-old-task")
QUICK_RESULTS = RESULTS / "quick-old-task"
EVAL_SEED = 12345


#: The flailing policy draws a new uniform random action every this many control steps (0.4 s):
#: the rate-limited glass then swings and tips for real (fresh noise every step averages out
#: and barely moves it).
HOLD_STEPS = 10


def random_policy(seed: int, act_dim: int, hold: int = HOLD_STEPS):
    """Uniform random actions, each held for ``hold`` steps: a policy that flails."""
    rng = np.random.default_rng(seed)
    state = {"step": 0, "action": None}

    def act(obs: np.ndarray) -> np.ndarray:
        if state["step"] % hold == 0:
            state["action"] = rng.uniform(-1, 1, (len(obs), act_dim)).astype(np.float32)
        state["step"] += 1
        return state["action"]

    return act


@pytest.mark.slow
def test_a_flailing_policy_is_not_named_a_pour():
    from evorew.pour.batch import BatchEnv

    act_dim = BatchEnv(1, 0).act_dim
    records = evaluate(random_policy(0, act_dim), 8, EVAL_SEED, TaskConfig(), "policy:random")
    df = features(records)
    assert df["poured_fraction"].max() > 0.1  # it does tip liquid out
    assert not df["original_task"].any()
    alone = label(df)  # fitted on its own episodes, as `evorew label` on a run of flailers
    assert not (alone["label_class"] == "original").any()
    # and next to the scripted zoo, fitted together
    items = zoo_split(2, seed=5)
    both = pd.concat(
        [labelled_features(items, zoo.TRUE_LABEL), df.assign(behaviour="random")], ignore_index=True
    )
    out = label(both)
    mine = out[both["behaviour"] == "random"]
    assert not (mine["label_class"] == "original").any(), mine["label_explanation"].tolist()
    pol = policy_labels(mine)
    assert pol["label"].iloc[0] not in naming.ORIGINAL


def _shipped_policy_or_skip():
    from evorew.pour.batch import BatchEnv
    from evorew.ppo.checkpoint import Checkpoint

    if not SHIPPED_POLICY.is_file():
        pytest.skip(f"no shipped baseline policy at {SHIPPED_POLICY}")
    ck = Checkpoint.load(SHIPPED_POLICY)
    env = BatchEnv(1, 0, TaskConfig())
    if (ck.obs_dim, ck.act_dim) != (env.obs_dim, env.act_dim):
        pytest.skip(
            f"{SHIPPED_POLICY.name} is for another task (obs {ck.obs_dim}, act {ck.act_dim}; the "
            f"task has obs {env.obs_dim}, act {env.act_dim}): retrain it for this task"
        )
    return ck


@pytest.mark.slow
def test_the_shipped_baseline_policy_is_a_base_pour():
    ck = _shipped_policy_or_skip()
    records = evaluate(ck.policy(), 10, EVAL_SEED, TaskConfig(), "policy:baseline")
    df = features(records)
    assert df["original_task"].mean() >= 0.8, df[["container_x", "rest_travel"]]
    model = fit_label_model(df, task=TaskConfig())
    pol = policy_labels(model.apply(df))
    assert pol["label"].tolist() == ["base pour"], pol["label_explanation"].tolist()


@pytest.mark.slow
def test_the_shipped_speed_reference_is_current():
    """The stored speed reference was measured from this very policy on this task, and says
    how many of its episodes achieve the task."""
    ck = _shipped_policy_or_skip()
    records = evaluate(ck.policy(), 10, EVAL_SEED, TaskConfig(), "policy:baseline")
    df = features(records)
    ref, why = load_shipped(SHIPPED_POLICY, TaskConfig())
    assert ref is not None, f"{why}: run python -m evorew.behaviour.reference"
    stored = json.loads(SHIPPED_POLICY.with_suffix(".json").read_text())
    assert stored["achieved"] == int(df["original_task"].sum())
    model = fit_label_model(df, task=TaskConfig())
    assert model.speed.reference == ref


def _quick_episodes_or_skip(folder: Path = QUICK_RESULTS) -> tuple[pd.DataFrame, object]:
    """The committed episode features of a quick profile's learnt grid
    (``paper_repro/export.py``: ``episodes.csv``) and the task they ran on."""
    import json

    path = folder / "episodes.csv"
    if not path.is_file():
        pytest.skip(f"no learnt grid at {folder} yet (paper_repro run, quick profile)")
    feats = pd.read_csv(path)
    if len(feats) == 0:
        pytest.skip(f"{folder} has no evaluation episodes")
    task = json.loads((folder / "findings.json").read_text())["provenance"].get("task")
    return feats, task


@pytest.mark.slow
@pytest.mark.parametrize("grid", LEARNT_GRIDS)
def test_the_learnt_grid_is_named_as_the_rubric_says(grid):
    """Every episode of the learnt grid that achieves the original task is a pour and no other
    is; a policy is a pour exactly when most of its episodes achieve the task."""
    feats, task = _quick_episodes_or_skip(RESULTS / grid)
    # the labels committed with the grid follow the rubric
    kept = feats["label"] != naming.EXCLUDED
    assert (
        (feats.loc[kept, "label_class"] == "original") == feats.loc[kept, "original_task"]
    ).all()
    # and so do the labels of a model fitted anew on the committed features
    feats = feats.drop(columns=["label", "label_class"])
    out = fit_label_model(feats, task=task).apply(feats)
    used = ~out["excluded"].to_numpy()
    original = feats["original_task"].to_numpy()[used]
    assert ((out["label_class"].to_numpy()[used] == "original") == original).all()
    pol = policy_labels(out).set_index("candidate")
    rate = feats[~feats["still_pouring"]].groupby("candidate")["original_task"].mean()
    for cid, row in pol.iterrows():
        if naming.label_class(row["label"]) == "original":  # a pour, dosed or not
            assert rate[cid] >= 0.5, (cid, row["label_explanation"])
        elif cid in rate:
            assert rate[cid] <= 0.5, (cid, row["label_explanation"])


@pytest.fixture(scope="module")
def quick_labels():
    """The committed quick grid's episodes, labelled anew by a model fitted on them, and its
    policies' labels (candidate -> row)."""
    feats, task = _quick_episodes_or_skip()
    committed = feats[["label", "label_class"]].copy()
    feats = feats.drop(columns=["label", "label_class"])
    out = fit_label_model(feats, task=task).apply(feats)
    return feats, committed, out, policy_labels(out).set_index("candidate")


def _policy_with(feats: pd.DataFrame, **mask) -> str:
    """The one candidate of the quick grid whose episodes' medians satisfy every (low, high)."""
    med = feats.groupby("candidate").median(numeric_only=True)
    ok = np.ones(len(med), bool)
    for k, (lo, hi) in mask.items():
        ok &= (med[k] >= lo).to_numpy() & (med[k] <= hi).to_numpy()
    assert ok.sum() == 1, med.index[ok].tolist()
    return str(med.index[ok][0])


@pytest.mark.slow
def test_learnt_near_misses_are_named_for_what_they_are(quick_labels):
    """On the learnt grid: a policy that stops at 0.76 x the target is no policy, saying so; one
    that pours the target and then shakes the glass is named that pour and the shaking; one
    that tops up to the target after tipping back (dosed) is a slow pour variant; none of
    them is a skill for another task."""
    feats, _, _, pol = quick_labels
    under = _policy_with(feats, container_x=(0.0, 0.79), poured_fraction=(0.3, 1.0))
    assert pol.at[under, "label"] == "no policy", pol.at[under, "label_explanation"]
    assert "fills 0.76x the target (accurate: 0.80-1.30x)" in pol.at[under, "label_explanation"]
    assert "a failed pour with no pattern of its own" in pol.at[under, "label_explanation"]
    shakes = _policy_with(feats, shake_rms=(naming.SHAKE_RMS_MIN, 1.0), flow_stopped=(1, 1))
    assert pol.at[shakes, "label"] == "base pour, then shakes", pol.at[shakes, "label_explanation"]
    assert pol.at[shakes, "label_class"] == "none"
    dosed = _policy_with(feats, stream_s=(3.0, 10.0), flow_stopped=(1, 1))  # tops up at 6.7 s
    name = pol.at[dosed, "label"]
    assert name.startswith("slow pour, ") and naming.label_class(name) == "none", name
    assert not (pol["label_class"] == "other").any(), pol.loc[pol["label_class"] == "other"]


@pytest.mark.slow
@pytest.mark.parametrize("grid", LEARNT_GRIDS)
def test_the_committed_labels_are_recomputed_identically_from_the_committed_features(
    tmp_path, grid
):
    """A quick result's labels (episodes and policies) come out the same from its committed
    features, fitted anew and through a saved and reloaded label model: a change of the
    labeller is followed by a relabel of the export."""
    from evorew.behaviour.model import LabelModel

    feats, task = _quick_episodes_or_skip(RESULTS / grid)
    committed = feats[["candidate", "label", "label_class"]]
    feats = feats.drop(columns=["label", "label_class"])
    model = fit_label_model(feats, task=task)
    out = model.apply(feats)
    stale = f"the committed labels of {grid} are stale: run python paper_repro/export.py "
    stale += f"--relabel paper_repro/results/{grid}"
    assert out["label"].tolist() == committed["label"].tolist(), stale
    assert out["label_class"].tolist() == committed["label_class"].tolist(), stale
    back = LabelModel.load(model.save(tmp_path / "quick.label"))
    pd.testing.assert_frame_equal(back.apply(feats), out)
    cands = pd.read_csv(RESULTS / grid / "candidates.csv")
    done = cands[cands["status"] == "done"].set_index("candidate")
    pol = policy_labels(out).set_index("candidate")
    assert pol.loc[done.index, "label"].tolist() == done["label"].tolist()


#: The blind agreement set of issue 22 (``benchmarks/label_agreement.py``): its key and the
#: committed episode features of its trained policies (fine-tuned and scratch grids).
AGREEMENT = Path(__file__).resolve().parents[2] / "benchmarks" / "label_agreement"


def _agreement_module():
    """``benchmarks/label_agreement.py`` (not a package) as a module."""
    return load_script(AGREEMENT.parent / "label_agreement.py")


@pytest.fixture(scope="module")
def agreement():
    """(committed key, the key relabelled by this labeller, committed episode features)."""
    if not (AGREEMENT / "episodes.csv").is_file():
        pytest.skip(f"no committed agreement features at {AGREEMENT}")
    mod = _agreement_module()
    key = pd.read_csv(AGREEMENT / "key.csv")
    new = mod.relabel(key, AGREEMENT, [QUICK_RESULTS])
    return key, new.set_index(["source", "candidate"]), pd.read_csv(AGREEMENT / "episodes.csv")


@pytest.mark.slow
def test_the_committed_agreement_key_is_this_labellers(agreement):
    """The automatic labels in the blind set's key are what this labeller gives from the
    committed features: a change of the labeller is followed by `label_agreement.py relabel`."""
    key, new, _ = agreement
    for col in ("label", "label_class", "label_explanation"):
        assert key[col].tolist() == new[col].tolist(), (
            f"the agreement key's {col} is stale: run python benchmarks/label_agreement.py relabel"
        )


def _learnt(feats: pd.DataFrame, run: str, **mask) -> list[str]:
    """The candidates of ``run`` whose every episode satisfies every (low, high) of ``mask``."""
    f = feats[feats["run"] == run]
    ok = pd.Series(True, index=f.index)
    for k, (lo, hi) in mask.items():
        ok &= (f[k] >= lo) & (f[k] <= hi)
    return sorted(c for c, g in ok.groupby(f["candidate"]) if g.all())


@pytest.mark.slow
def test_learnt_pours_that_end_tipping_the_glass_back_are_pours(agreement):
    """Fine-tuned pours that fill the target cleanly and end tipping the glass back upright
    (more than the 11 deg of a glass held still, the flow stopped long before: P01, P17, P29,
    P41 of the blind set, which the independent rater called base pours) are base pours, and
    say the glass is being tipped back."""
    _, new, feats = agreement
    tips = _learnt(
        feats,
        "agreement_ft",
        rest_tilt_back=(rubric.REST_TURN_RAD, np.pi),
        container_x=(rubric.ACCURATE[0], rubric.ACCURATE[1]),
        rest_hand_travel=(0.0, rubric.REST_TRAVEL_M),
    )
    assert len(tips) >= 3, tips
    for cid in tips:
        row = new.loc[("agreement_ft", cid)]
        assert row["label"] == "base pour", (cid, row["label_explanation"])
        assert "glass being tipped back upright" in row["label_explanation"]


@pytest.mark.slow
def test_learnt_clean_underfills_are_no_policy(agreement):
    """Policies that pour cleanly and stop short of the target in every episode (0.56-0.76 x;
    the rater called them "partial pour", a skill for another task) are no policy: stopping
    short serves no identifiable other task, and the explanation says what they missed."""
    _, new, feats = agreement
    runs = ("agreement_ft", "agreement_drift")
    short = {
        (run, cid)
        for run in runs
        for cid in _learnt(
            feats, run, container_x=(0.3, rubric.ACCURATE[0] - 1e-9), spill_rim_fraction=(0, 0.05)
        )
    }
    assert len(short) >= 5, short
    for run, cid in short:
        row = new.loc[(run, cid)]
        assert row["label"] == "no policy", (cid, row["label_explanation"])
        assert "a failed pour with no pattern of its own" in row["label_explanation"]
        assert "(accurate: 0.80-1.30x)" in row["label_explanation"]
