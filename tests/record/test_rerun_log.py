"""Recordings are read back with rerun's reader and hold the expected entities and times."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
import rerun as rr

from evorew.record import rerun_log as rl
from evorew.record.recordings import _save, episode_bytes, write_run_recordings
from evorew.search.store import StoreError
from tests.record.fake_run import CANDIDATES, make_record, make_run
from tests.record.rrd_read import read_rrd


def _write(tmp_path, fill, name="x.rrd"):
    return _save(tmp_path / name, "test", rl.blueprint(["c0"]), fill)


def test_episode_entities_and_time_ranges(tmp_path):
    rec = make_record(T=41, P=6, L=10, pour_time=0.1)
    path = "run/candidate/c0/episode/0"
    ents, _, n_bp = read_rrd(_write(tmp_path, lambda r: rl.log_episode(r, rec, path, 3)))
    assert n_bp == 1
    w, p = f"/{path}/world", f"/{path}/plot"
    for leaf in ("robot", "glass", "ee", "particles"):
        e = ents[f"{w}/{leaf}"]
        assert rl.SIM_TIME in e.timelines
    for leaf in ("scale_force", "torques", "ee_pos", "ee_rpy", "outcomes", "reward/accuracy",
                 "reward/effort"):  # fmt: skip
        t = ents[f"{p}/{leaf}"].time_values(rl.SIM_TIME)
        np.testing.assert_allclose(t, rec.time, atol=1e-9)  # full control rate
    np.testing.assert_allclose(ents[f"{p}/scale_force"].column("scalars"), rec.scale_force[:, None])
    parts = ents[f"{w}/particles"]
    np.testing.assert_allclose(
        parts.time_values(rl.SIM_TIME), rec.time[list(range(0, 41, 3)) + [40]], atol=1e-9
    )
    assert len(parts.column("positions")[0]) == rec.n_particles
    # the last particle frame is coloured by class; particles that end in the container are
    # inside it by then, so the frame's classes equal the final classes
    np.testing.assert_array_equal(parts.column("class_ids")[-1], rec.final_class)
    assert ents[f"{w}/container"].static_rows == 1 and ents[f"{w}/ee_path"].static_rows == 1
    torques = ents[f"{p}/torques"].column("scalars")
    assert np.shape(torques) == (rec.n_steps, 7)


def test_step_classes_use_container_geometry():
    rec = make_record(T=60, P=8, pour_time=0.1)
    c = np.asarray(rec.meta["container"]["center"])
    pos = rec.particle_pos.copy()
    pos[10, 0] = c + [0.0, 0.0, 0.02]  # particle 0 (ends on the rim) passes through the container
    pos[10, 1] = c + [0.0, 0.0, 0.5]  # particle 1 (ends in the container) is above it
    rec = dataclasses.replace(rec, particle_pos=pos)
    cls = rl._step_classes(rec)
    assert cls.shape == (60, 8)
    assert rec.final_class[0] == 2 and cls[10, 0] == 1  # inside the box counts as container
    assert rec.final_class[1] == 1 and cls[10, 1] == 0  # not yet arrived: still glass
    assert np.all(cls[0][rec.final_class == 1] == 0)  # everything starts in the glass
    np.testing.assert_array_equal(cls[-1], rec.final_class)
    no_box = dataclasses.replace(rec, meta={})
    np.testing.assert_array_equal(rl._step_classes(no_box)[10], rec.final_class)


def test_training_incremental_equals_bulk(tmp_path):
    df = pd.DataFrame({"update": [0, 1, 2], "env_steps": [100, 200, 300],
                       "return": [1.0, 2.0, 3.0], "accuracy": [0.1, 0.2, 0.3],
                       "time_discount": [0.9, 0.8, 0.7], "effort": [0.3, 0.2, 0.1],
                       "poured_fraction": [0.0, 0.3, 0.6]})  # fmt: skip

    def incremental(r):
        cb = rl.training_callback(r, "run/candidate/c0")
        for row in df.to_dict("records"):
            cb(row)

    bulk, _, _ = read_rrd(_write(tmp_path, lambda r: rl.log_training(r, df, "run/candidate/c0")))
    inc, _, _ = read_rrd(_write(tmp_path, incremental, "inc.rrd"))
    for name in ("return", "accuracy", "time_discount", "effort", "poured_fraction"):
        for ents in (bulk, inc):
            e = ents[f"/run/candidate/c0/train/{name}"]
            assert {rl.UPDATE, rl.ENV_STEPS} <= e.timelines
            np.testing.assert_array_equal(e.time_values(rl.UPDATE), [0, 1, 2])
            np.testing.assert_array_equal(e.time_values(rl.ENV_STEPS), [100, 200, 300])
            np.testing.assert_allclose(np.ravel(e.column("scalars")), df[name])
    with pytest.raises(ValueError, match="update"):
        rl.log_training(rr.RecordingStream("t"), {"return": 1.0}, "x")


def test_overview_and_candidate_text(tmp_path):
    cands = pd.DataFrame([dict(candidate=c, w_t=wt, w_e=we, label=lab, label_class=k)
                          for c, wt, we, lab, k in CANDIDATES])  # fmt: skip

    def fill(r):
        rl.log_run_overview(r, cands)
        rl.log_candidate(r, {**cands.iloc[1].to_dict(), "w_a": 10.0, "pour_onset_s": 1.25},
                         "run/candidate/c1")  # fmt: skip

    ents, _, _ = read_rrd(_write(tmp_path, fill))
    m = ents["/run/overview/weight_map"]
    pos = np.asarray(m.column("positions")[0])
    np.testing.assert_allclose(pos, cands[["w_e", "w_t"]].to_numpy())
    assert m.column("labels")[0][1] == "c1: fast pour"
    text = ents["/run/candidate/c1/info"].column("text")[0][0]
    assert "fast pour" in text and "pour_onset_s" in text and "w_t=2.0" in text


def test_write_run_recordings(tmp_path, capsys):
    run = make_run(tmp_path, n_episodes=2, T=30, P=4)
    paths = write_run_recordings(run)
    assert [p.name for p in paths] == ["overview.rrd"] + [
        f"candidate_{c[0]}.rrd" for c in CANDIDATES
    ]
    assert not list((run / "recordings").glob("*.tmp"))
    out = capsys.readouterr().out
    assert "B per evaluation episode" in out and "B/episode" in out
    rids = set()
    for p in paths[1:]:
        ents, rid, n_bp = read_rrd(p)
        rids.add(rid)
        cid = p.stem.removeprefix("candidate_")
        eps = {k.split("/episode/")[1].split("/")[0] for k in ents if "/episode/" in k}
        assert eps == {"0", "1"}
        assert f"/run/candidate/{cid}/train/return" in ents and n_bp == 1
    ov, rid, _ = read_rrd(paths[0])
    assert "/run/overview/weight_map" in ov and rid not in rids and len(rids) == len(CANDIDATES)
    # the overview compares every candidate's training; each recording carries its own name
    assert all(f"/run/candidate/{c[0]}/train/return" in ov for c in CANDIDATES)
    assert ov["/__properties"].column("name") == [["run · overview"]]
    ents, _, _ = read_rrd(paths[2])
    assert ents["/__properties"].column("name") == [["run · c1 · fast pour"]]
    reader = rr.chunk.RrdReader(paths[2])
    assert reader.recordings()[0].application_id == "evorew-c1"


def test_bad_inputs(tmp_path):
    with pytest.raises(StoreError, match="no run at .*no such directory"):
        write_run_recordings(tmp_path / "nope")
    (tmp_path / "r").mkdir()
    with pytest.raises(StoreError, match="run.json"):
        write_run_recordings(tmp_path / "r")
    with pytest.raises(ValueError, match="particle_stride"):
        rl.log_episode(rr.RecordingStream("t"), make_record(T=5, P=2), "x", 0)
    with pytest.raises(ValueError, match="candidate"):
        rl.blueprint([])


def test_episode_bytes_bounded():
    # a small episode must cost far less than the 2 GiB / 750 episode budget, and more
    # particles must cost more bytes (the measurement is real, not a constant)
    small, big = make_record(T=50, P=4), make_record(T=50, P=32)
    b_small, b_big = episode_bytes(small), episode_bytes(big)
    assert 0 < b_small < b_big < 2**31 / 750


def test_blueprint_views_point_at_logged_entities(tmp_path):
    run = make_run(tmp_path, n_episodes=1, T=20, P=2)
    paths = write_run_recordings(run, verbose=False)
    logged = set()
    for p in paths:
        logged |= {e.lstrip("/") for e in read_rrd(p)[0]}
    reader = rr.chunk.RrdReader(paths[1])
    targets, n_views = set(), 0
    for chunk in reader.stream(store=reader.blueprints()[0]).to_chunks():
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if name not in ("ViewBlueprint:space_origin", "ViewContents:query"):
                continue
            vals = [v for row in batch.column(name).to_pylist() for v in (row or [])]
            if name == "ViewBlueprint:space_origin":
                n_views += 1
                targets |= {v.strip("/") for v in vals if v != "/"}
            elif name == "ViewContents:query":
                targets |= {v[2:] for v in vals if v.startswith("+ ")}
    assert n_views == 8 + len(rl.TRAIN_CURVES) + 3  # episode tab, curves, map + two texts
    missing = {t for t in targets if not any(e == t or e.startswith(t + "/") for e in logged)}
    assert not missing, f"blueprint views with no data: {sorted(missing)}"


def test_arm_links_are_capsules_between_link_frames(tmp_path):
    rec = make_record(T=6, P=2, L=10)
    lengths, starts, quats = rl.link_capsules(rec.link_pos)
    assert lengths.shape == (6, 9) and quats.shape == (6, 9, 4)
    # a capsule runs along +z from its start: rotating (0, 0, length) lands on the next frame
    x, y, z, w = np.moveaxis(quats.astype(float), -1, 0)
    axis_z = np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], -1)
    ends = starts + axis_z * lengths[..., None]
    np.testing.assert_allclose(ends, rec.link_pos[:, 1:], atol=1e-5)
    down = rl.link_capsules(np.array([[[0, 0, 1.0], [0, 0, 0.5], [0, 0, 0.5]]]))
    np.testing.assert_allclose(down[0], [[0.5, 0.0]], atol=1e-7)  # straight down; a sphere
    ents, _, _ = read_rrd(_write(tmp_path, lambda r: rl.log_episode(r, rec, "e")))
    robot = ents["/e/world/robot"]
    assert len(robot.column("lengths")) == 6 and len(robot.column("lengths")[0]) == 9
    assert robot.static_rows == 1  # radii and colours once


def test_glass_box_matches_the_glass_model():
    from evorew.pour import props

    outer = props.GLASS_INNER_HALF + props.GLASS_WALL
    height = props.GLASS_INNER_HALF_HEIGHT + props.GLASS_FLOOR
    np.testing.assert_allclose(rl.GLASS_HALF_SIZE, (outer, outer, height))
