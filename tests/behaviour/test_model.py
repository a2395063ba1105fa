"""Label models end to end on the synthetic zoo: names, exclusion, persistence, policies."""

import numpy as np
import pandas as pd
import pytest

from evorew.behaviour import naming
from evorew.behaviour.features import features
from evorew.behaviour.model import (
    LabelModel,
    LabelModelError,
    fit_label_model,
    label,
    policy_labels,
)
from evorew.behaviour.quality import labelled_features
from tests.behaviour import synth


def test_fit_names_the_zoo_and_applies_to_a_new_split(zoo_fit, zoo_test, zoo_model):
    model = zoo_model
    fitted = model.apply(zoo_fit)
    assert (fitted["label"] == zoo_fit["true_label"]).mean() >= 0.9
    new = model.apply(zoo_test)
    assert (new["label"] == zoo_test["true_label"]).mean() >= 0.9
    assert set(new["label_class"]) == {"original", "other", "none"}
    row = new[new["label"] == "fast pour"].iloc[0]
    assert row["label_explanation"].startswith("fast pour: original task (fills ")
    assert (
        f"(base {model.baseline_time:.1f} s from baseline configuration"
        in (row["label_explanation"])
    )
    # the zoo's baseline configuration is its base pour script
    base = zoo_fit.loc[zoo_fit["behaviour"] == "base_pour", "time_to_target"]
    assert model.speed.reference.source == "baseline configuration"
    assert model.baseline_time == pytest.approx(float(np.median(base)))


def test_a_pour_is_exactly_an_episode_that_achieves_the_original_task(zoo_fit, zoo_model):
    out = zoo_model.apply(zoo_fit)
    assert (out["label_class"] == "original").tolist() == zoo_fit["original_task"].tolist()
    # the same pours with the rubric failed (e.g. still swinging at the end) are not pours
    failed = zoo_fit.assign(original_task=False)
    again = zoo_model.apply(failed)
    assert not (again["label_class"] == "original").any()
    pours = zoo_fit["original_task"].to_numpy()
    assert (again.loc[pours, "cluster"] >= 0).all()  # clustered and named like the others


def test_supplied_reference_moves_the_speed_labels(zoo_fit):
    slow_base = label(zoo_fit, method="kmeans", reference=20.0)
    pours = slow_base["label_class"] == "original"
    assert pours.any() and (slow_base.loc[pours, "label"] == "fast pour").all()
    with pytest.raises(ValueError, match="reference"):
        fit_label_model(zoo_fit, reference=-1.0)
    with pytest.raises(ValueError, match="lacks"):
        fit_label_model(zoo_fit.drop(columns="original_task"))


def test_a_flail_and_dump_next_to_pours_is_no_policy(zoo_fit):
    """Everything dumped into the container (1.67 x the target) and the arm swinging at the
    end. Fitted alongside the zoo, the dumps are a failure, not a skill: no policy, saying what
    they missed."""
    rng = np.random.default_rng(3)
    dumps = []
    for i in range(6):
        p = synth.variant("base_pour", rng)
        r = synth.synth_record("base_pour", p, 200 + i)
        ee = r.ee_pos.copy()
        ee[:, 0] += 0.2 * np.sin(2 * np.pi * 0.4 * r.time) * (r.time > 3)  # keeps swinging
        everything = np.full(r.n_particles, 1)  # CONTAINER
        release = 2.0 + 0.05 * np.arange(r.n_particles)
        d = synth.make_record(
            r.time, ee, r.ee_rpy, r.scale_force, release, everything, r.particle_pos[-1]
        )
        dumps.append(("dump", p, d))
    df = pd.concat([zoo_fit, labelled_features(dumps, {"dump": "?"})], ignore_index=True)
    out = label(df)
    mine = out[df["behaviour"] == "dump"]
    assert set(mine["label"]) == {"no policy"}
    why = mine["label_explanation"].iloc[0]
    assert "a failed pour with no pattern of its own" in why
    assert "misses the original task: fills 1.67x the target" in why


def test_still_pouring_episodes_are_excluded_and_counted(zoo_fit):
    df = zoo_fit.copy()
    df.loc[df.index[:5], "still_pouring"] = True
    out = label(df, method="kmeans")
    assert (out["label"][:5] == naming.EXCLUDED).all() and out["excluded"][:5].all()
    assert (out["label_class"][:5] == "none").all()
    assert not out["excluded"][5:].any()
    everyone = df.assign(still_pouring=True)
    out = label(everyone)
    assert (out["label"] == naming.EXCLUDED).all()
    with pytest.raises(ValueError, match="still pouring"):
        fit_label_model(everyone)
    pol = policy_labels(out)
    assert (pol["label"] == naming.EXCLUDED).all() and pol["label_agreement"].isna().all()
    assert (pol["n_excluded"] == pol["n_episodes"]).all()


def test_a_single_episode_and_a_single_cluster():
    rec = synth.synth_record("no_policy", synth.variant("no_policy", np.random.default_rng(1)), 1)
    out = label(features([rec]))
    assert out["label"].tolist() == ["no policy"] and out["label_class"].tolist() == ["none"]
    many = features(
        [
            synth.synth_record("no_policy", synth.variant("no_policy", np.random.default_rng(s)), s)
            for s in range(6)
        ]
    )
    out = label(many)
    assert set(out["label"]) == {"no policy"}


def test_policy_majority_and_agreement():
    ep = pd.DataFrame(
        {
            "candidate": ["a", "a", "a", "b", "b"],
            "excluded": [False, False, True, False, False],
            "label": ["fast pour", "fast pour", "excluded", "mixing", "watering"],
            "label_explanation": [
                "fast pour: x",
                "fast pour: x",
                "excluded",
                "mixing: y",
                "watering: z",
            ],
        }
    )
    pol = policy_labels(ep).set_index("candidate")
    assert pol.loc["a", "label"] == "fast pour" and pol.loc["a", "label_agreement"] == 1.0
    assert pol.loc["a", "label_class"] == "original" and pol.loc["a", "n_excluded"] == 1
    assert "1 still pouring" in pol.loc["a", "label_explanation"]
    assert pol.loc["b", "label"] == "mixing"  # a tie goes to the alphabetically first label
    assert pol.loc["b", "label_agreement"] == 0.5


def test_a_pattern_of_its_own_while_pouring_is_novel_a_plain_spill_is_not(zoo_fit):
    rng = np.random.default_rng(5)
    dumps, twirls = [], []
    for i in range(6):
        p = synth.variant("base_pour", rng)
        # "dump": pours everything beside the container, moving like the pours: a failure
        dumps.append(("dump", p, synth.synth_record("base_pour", {**p, "spill": 1.0}, 100 + i)))
        # "twirl": pours into the container while turning the glass about the vertical, and
        # keeps turning it to the end: a pattern of its own while pouring
        r = synth.synth_record("base_pour", p, 200 + i)
        rpy = r.ee_rpy.copy()
        rpy[:, 2] = 0.6 * np.sin(2 * np.pi * 0.3 * r.time)
        twirls.append(
            ("twirl", p, synth.make_like(r, ee_rpy=rpy, glass_quat=synth.quat_from_rpy(rpy)))
        )
    new = labelled_features(dumps + twirls, {"dump": "?", "twirl": "?"})
    assert new.loc[new["behaviour"] == "twirl", "twist"].min() > 2 * naming.NOVEL_MOTION["twist"]
    df = pd.concat([zoo_fit, new], ignore_index=True)
    out = label(df)
    assert set(out.loc[df["behaviour"] == "dump", "label"]) == {"no policy"}
    assert set(out.loc[df["behaviour"] == "twirl", "label"]) == {"novel-1"}
    why = out.loc[df["behaviour"] == "twirl", "label_explanation"].iloc[0]
    assert why.startswith("novel-1: a pattern its 6 episodes repeat while pouring: turns about")
    assert "misses the original task: " in why and "at rest" in why


def test_save_load_roundtrip_and_corrupt_files(zoo_model, zoo_test, tmp_path):
    model = zoo_model
    path = model.save(tmp_path / "m.label")
    back = LabelModel.load(path)
    pd.testing.assert_frame_equal(back.apply(zoo_test), model.apply(zoo_test))
    assert back.baseline_time == model.baseline_time and back.speed == model.speed
    blob = path.read_bytes()
    (tmp_path / "cut.label").write_bytes(blob[: len(blob) // 2])
    with pytest.raises(LabelModelError, match="corrupt or truncated"):
        LabelModel.load(tmp_path / "cut.label")
    (tmp_path / "foreign.label").write_bytes(b"hello")
    with pytest.raises(LabelModelError, match="not an evorew label model"):
        LabelModel.load(tmp_path / "foreign.label")
    with pytest.raises(LabelModelError, match="no label model"):
        LabelModel.load(tmp_path / "missing.label")
    assert not list(tmp_path.glob("*.tmp"))


class _Payload:
    """Unpickling this runs ``Path.touch(marker)``: what a crafted model file could carry."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        import pathlib

        return (pathlib.Path.touch, (self.marker,))


def test_a_file_carrying_a_pickle_is_refused_without_running_it(zoo_model, tmp_path):
    """Loading a label model never unpickles: a crafted file (the old format's magic line and
    header before a pickle, a bare pickle, or an .npz whose entry is a pickled object array)
    is refused, and the code it carries does not run."""
    import json
    import pickle

    from evorew.behaviour.model import OLD_MAGIC
    from evorew.io import HEADER_KEY

    marker = tmp_path / "ran"
    payload = pickle.dumps(_Payload(marker))
    pickle.loads(payload)  # the payload works: unpickling it makes the marker
    assert marker.is_file()
    marker.unlink()
    old = tmp_path / "old.label"
    old.write_bytes(OLD_MAGIC + json.dumps({"version": 2}).encode() + b"\n" + payload)
    with pytest.raises(LabelModelError, match=r"earlier evorew.*evorew label RUN --save-model"):
        LabelModel.load(old)
    bare = tmp_path / "bare.label"
    bare.write_bytes(payload)
    with pytest.raises(LabelModelError, match="not an evorew label model"):
        LabelModel.load(bare)
    path = zoo_model.save(tmp_path / "m.label")
    with np.load(path) as z:
        entries = {k: z[k] for k in z.files}
    entries["labels"] = np.array([_Payload(marker)], dtype=object)
    crafted = tmp_path / "crafted.label"
    with open(crafted, "wb") as f:
        np.savez(f, **entries)
    with pytest.raises(LabelModelError, match="corrupt or truncated"):
        LabelModel.load(crafted)
    assert not marker.exists()
    assert HEADER_KEY in entries


def test_another_kind_or_version_is_refused_with_how_to_refit(zoo_model, tmp_path):
    from evorew.io import save_npz

    save_npz(tmp_path / "ck.label", {"kind": "evorew.ppo.Checkpoint", "version": 1}, {})
    with pytest.raises(LabelModelError, match="not an evorew.LabelModel"):
        LabelModel.load(tmp_path / "ck.label")
    save_npz(tmp_path / "v9.label", {"kind": "evorew.LabelModel", "version": 9}, {})
    with pytest.raises(LabelModelError, match=r"version 9; this evorew reads version 3: refit"):
        LabelModel.load(tmp_path / "v9.label")


def test_a_policy_faster_than_the_baseline_on_every_liquid_is_fast(tmp_path):
    """Randomised episodes: each liquid sets the pace (the baseline takes 1.2, 2.0 and 3.3 s),
    so the pooled times of a policy 0.6 x and one 1.9 x the baseline's overlap the baseline's
    own. Paired with the baseline's pour of the same episode they are fast and slow."""
    recs = [
        synth.synth_record("base_pour", synth.variant("base_pour", np.random.default_rng(i)), i)
        for i in range(9)
    ]
    df = features(recs)
    base = np.array([1.2, 2.0, 3.3])
    df["candidate"] = ["b"] * 3 + ["f"] * 3 + ["s"] * 3
    df["seed"], df["episode"] = 7, [0, 1, 2] * 3
    df["time_to_target"] = np.concatenate([base, 0.6 * base, 1.9 * base])
    df["baseline_config"] = df["candidate"] == "b"
    assert df["original_task"].all()
    model = fit_label_model(df, method="kmeans")
    assert model.speed.paired and model.speed.reference.time_s == pytest.approx(2.0)
    pol = policy_labels(model.apply(df)).set_index("candidate")["label"]
    assert pol.to_dict() == {"b": "base pour", "f": "fast pour", "s": "slow pour"}
    out = model.apply(df)
    why = out.loc[df["candidate"] == "f", "label_explanation"].iloc[2]
    assert "target in the container at 2.0 s, 1.2 s paired with the baseline's pour" in why
    assert "times paired with the baseline's on the same episodes" in model.speed.describe()
    again = LabelModel.load(model.save(tmp_path / "paired.label"))
    assert again.speed == model.speed and again.apply(df)["label"].equals(out["label"])
    # unpaired (each episode seeded apart) the liquid passes for speed: the baseline's own
    # three pours come out fast, base and slow
    alone = df.assign(seed=np.arange(9))
    solo = fit_label_model(alone, method="kmeans")
    assert not solo.speed.paired
    labels = solo.apply(alone)["label"]
    assert labels[df["candidate"] == "b"].tolist() == ["fast pour", "base pour", "slow pour"]
