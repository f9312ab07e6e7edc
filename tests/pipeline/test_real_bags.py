"""smooth --bag on the real leg_tracker recordings: furniture is rejected, the walking person is
tracked (the README's real-scan claims, on the validation bags), and the annotation only scores."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from socialfg import api
from socialfg.config import load_config
from socialfg.evaluation.real_scans import FULL_BAG_TOPIC, VALIDATION_BAGS

BAGS = Path(__file__).resolve().parents[2] / "data" / "real-scans" / "leg_tracker"


@pytest.fixture(scope="module")
def model():
    return api.load_model(None)


def _smooth(model, name, out, **kw):
    return api.smooth_bag(BAGS / f"{name}.bag", scan_topic=FULL_BAG_TOPIC[name], model=model, cfg=load_config(),
                          out=out, animation="none", annotations=BAGS / f"{name}_extracted.bag", **kw)


@pytest.mark.parametrize("name", VALIDATION_BAGS)
def test_validation_bag_tracks_the_person_and_not_the_furniture(model, name, tmp_path):
    s = _smooth(model, name, tmp_path)
    r = s["real_scans"]
    assert r["scans_scored"] >= 250
    # README table (results/real_scans): detector after background rejection, then the trackers
    assert r["detector"]["recall"] >= 0.94 and r["detector"]["other_per_scan"] <= 0.3, r["detector"]
    assert r["vanilla"]["other_per_scan"] <= 0.25, r["vanilla"]
    assert r["fg"]["other_per_scan"] <= 0.3, r["fg"]  # its front end confirms by motion too
    assert r["fg_offline"]["recall"] >= 0.97 and r["fg_offline"]["other_per_scan"] <= 0.5, r["fg_offline"]
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["real_scans"] == r


def test_background_rejection_is_what_removes_the_furniture(model, tmp_path):
    on = _smooth(model, "positive_4", tmp_path / "on")["real_scans"]
    off = _smooth(model, "positive_4", tmp_path / "off", background=False)["real_scans"]
    assert off["vanilla"]["other_per_scan"] > 5 * max(on["vanilla"]["other_per_scan"], 0.05)


def test_annotations_only_score(model, tmp_path):
    """The annotation never reaches the robot side: the tracks are the same with or without it."""
    cfg = load_config()
    a = api.smooth_bag(BAGS / "positive_7.bag", scan_topic="/rear_scan", model=model, cfg=cfg, out=tmp_path / "a",
                       animation="none", max_scans=120)
    b = api.smooth_bag(BAGS / "positive_7.bag", scan_topic="/rear_scan", model=model, cfg=cfg, out=tmp_path / "b",
                       animation="none", max_scans=120, annotations=BAGS / "positive_7_extracted.bag")
    assert "real_scans" not in a and "real_scans" in b
    ta, tb = (pq.read_table(p / "tracks.parquet").to_pydict() for p in (tmp_path / "a", tmp_path / "b"))
    assert len(ta["track_id"]) > 50
    for k in ta:
        np.testing.assert_array_equal(np.asarray(ta[k]), np.asarray(tb[k]), err_msg=k)


def test_occlusion_factors_do_not_drag_the_person_off_a_dropout(model, tmp_path):
    """Training bag positive_6: in one scan the person's legs return nothing, so their place reads
    as seen free; without the shift bound the smoother's occlusion factors dragged the track 0.8 m
    off its own detections and lost the person for 10 scans (recall 0.947, docs/choices.md)."""
    from dataclasses import replace

    cfg = load_config()
    unbounded = replace(cfg, offline=replace(cfg.offline, occlusion_max_shift_m=1e9))
    kw = dict(scan_topic=FULL_BAG_TOPIC["positive_6"], model=model, animation="none",
              annotations=BAGS / "positive_6_extracted.bag")
    on = api.smooth_bag(BAGS / "positive_6.bag", cfg=cfg, out=tmp_path / "on", **kw)["real_scans"]
    off = api.smooth_bag(BAGS / "positive_6.bag", cfg=unbounded, out=tmp_path / "off", **kw)["real_scans"]
    assert on["fg_offline"]["recall"] >= 0.99, on["fg_offline"]
    assert off["fg_offline"]["recall"] < 0.97, off["fg_offline"]  # the fault the bound removes
    assert on["detector"] == off["detector"]  # only the smoother differs
