"""Plain data types: validation and the .npz round trip of a learned social model."""
from dataclasses import replace

import numpy as np
import pytest

from socialfg.errors import DataFormatError, ShapeError
from socialfg.types import Calibration, GridSpec, SocialModel, TieModel, Trajectories, WalkableMap


def test_social_model_roundtrip(tmp_path):
    r, t = np.linspace(0, 5, 21), np.linspace(-np.pi, np.pi, 37)
    rng = np.random.default_rng(0)
    ties = TieModel(r, t, rng.random((20, 36)), rng.random((20, 36)), 1.0, 10, 20)
    walk = WalkableMap(GridSpec(np.array([-1.0, -2.0]), 4.0, (8, 12)), rng.random((8, 12)) > 0.5)
    model = SocialModel(ties, Calibration(0.3, -1.2, 0.5, "kernel", 0.5, 0.07, (0.2, -0.5, 0.1)), walk)
    model.save(tmp_path / "m.npz")
    back = SocialModel.load(tmp_path / "m.npz")
    np.testing.assert_array_equal(back.ties.strong, ties.strong)
    assert (back.ties.n_strong, back.ties.n_absent) == (10, 20)
    assert back.calibration == model.calibration
    np.testing.assert_array_equal(back.walkable.mask, walk.mask)
    assert back.walkable.grid.cells_per_m == 4.0
    assert not list(tmp_path.glob("*.tmp*"))


def test_tracker_calibrations_roundtrip_and_are_used_by_their_tracker_only(tmp_path):
    r, t = np.linspace(0, 5, 21), np.linspace(-np.pi, np.pi, 37)
    rng = np.random.default_rng(1)
    ties = TieModel(r, t, rng.random((20, 36)), rng.random((20, 36)), 1.0, 10, 20)
    own = Calibration(0.3, -1.2, 0.5, "kernel", 0.5, 0.07, (0.2, -0.5, 0.1))
    off = Calibration(0.4, -2.0, 0.5, "kernel", 0.5, 0.09, (0.1, -0.4, 0.3))
    model = SocialModel(ties, own, tracker_calibrations={"fg_offline": off})
    model.save(tmp_path / "m.npz")
    back = SocialModel.load(tmp_path / "m.npz")
    assert back.calibration == own and back.tracker_calibrations == {"fg_offline": off}
    assert back.for_tracker("fg_offline").calibration == off
    assert back.for_tracker("fg") is back  # no calibration of its own: Vanilla-MOT's view
    old = SocialModel(ties, own)  # a file written before tracker calibrations
    old.save(tmp_path / "old.npz")
    assert SocialModel.load(tmp_path / "old.npz").tracker_calibrations == {}


def test_a_fitted_draw_floor_roundtrips_and_a_model_without_one_loads_none(tmp_path):
    r, t = np.linspace(0, 5, 21), np.linspace(-np.pi, np.pi, 37)
    rng = np.random.default_rng(2)
    ties = TieModel(r, t, rng.random((20, 36)), rng.random((20, 36)), 1.0, 10, 20)
    own = Calibration(0.3, -1.2, 0.5, "kernel", 0.5, 0.07, (0.2,), draw_min_q=0.0)
    off = Calibration(0.4, -2.0, 0.5, "kernel", 0.5, 0.09, (0.1,), draw_min_q=0.5)
    SocialModel(ties, own, tracker_calibrations={"fg_offline": off}).save(tmp_path / "m.npz")
    back = SocialModel.load(tmp_path / "m.npz")
    assert back.calibration.draw_min_q == 0.0 and back.tracker_calibrations["fg_offline"].draw_min_q == 0.5
    SocialModel(ties, replace(own, draw_min_q=None)).save(tmp_path / "none.npz")
    with np.load(tmp_path / "none.npz") as z:
        assert "calib_floor" not in z.files  # the file an older reader knows
    assert SocialModel.load(tmp_path / "none.npz").calibration.draw_min_q is None


def test_calibration_summary_is_strict_json_with_every_field_and_the_tracker_views():
    import json

    r, t = np.linspace(0, 5, 21), np.linspace(-np.pi, np.pi, 37)
    rng = np.random.default_rng(3)
    ties = TieModel(r, t, rng.random((20, 36)), rng.random((20, 36)), 1.0, 10, 20)
    closed = Calibration(0.3, -1.2, 0.5, "kernel", 0.5, np.inf, (0.2, -0.5))
    off = Calibration(0.4, -2.0, 0.4, "disk", 0.5, 0.09, (), draw_min_q=0.5)
    s = SocialModel(ties, closed, tracker_calibrations={"fg_offline": off}).calibration_summary()
    json.dumps(s, allow_nan=False)  # a closed gate must not write "Infinity"
    assert s["gate_min_density"] is None and s["a"] == 0.3 and s["context"] == [0.2, -0.5]
    assert s["target"] == "kernel" and s["draw_min_q"] is None
    assert s["trackers"] == {"fg_offline": {"a": 0.4, "b": -2.0, "context": [], "gate_min_density": 0.09,
                                            "draw_min_q": 0.5, "target": "disk", "label_radius_m": 0.4,
                                            "kernel_sigma_m": 0.5}}
    assert SocialModel(ties, off).calibration_summary()["trackers"] == {}


def test_bad_model_file(tmp_path):
    p = tmp_path / "x.npz"
    p.write_bytes(b"not a zip")
    with pytest.raises(DataFormatError, match="x.npz"):
        SocialModel.load(p)


def test_trajectories_validate():
    ok = dict(frame=[0, 0, 1], t=[0.0, 0.0, 0.1], agent_id=[1, 2, 1], pos=np.zeros((3, 2)), vel=np.zeros((3, 2)), fps=10.0)
    tr = Trajectories(**ok)
    assert tr.frame_slice(0) == slice(0, 2) and not tr.pos.flags.writeable
    with pytest.raises(ShapeError, match="sorted"):
        Trajectories(**{**ok, "agent_id": [2, 1, 1]})
    with pytest.raises(ShapeError, match="NaN"):
        Trajectories(**{**ok, "pos": np.full((3, 2), np.nan)})


def test_grid_indexing():
    g = GridSpec.around(np.zeros(2), half_size_m=1.0, cells_per_m=8.0)
    assert g.shape == (16, 16)
    iy, ix, inside = g.to_index(np.array([[0.01, -0.01], [5.0, 0.0]]))
    assert (iy[0], ix[0]) == (7, 8) and inside.tolist() == [True, False]
    np.testing.assert_allclose(g.centers()[iy[0], ix[0]], [0.0625, -0.0625])
