"""Finite differences, resampling and the temporal split: known answers, then real data."""
from pathlib import Path

import numpy as np
import pytest

from socialfg.data import finite_difference_velocity, load_eth, load_hermes, resample, split_frame, temporal_split
from socialfg.errors import InputError, ShapeError
from socialfg.types import Trajectories

RAW = Path(__file__).resolve().parents[2] / "data/raw"


def _table(frame, agent, pos, fps=10.0, vel=None):
    frame, agent = np.asarray(frame), np.asarray(agent)
    pos = np.asarray(pos, dtype=float)
    o = np.lexsort((agent, frame))
    vel = np.zeros_like(pos) if vel is None else np.asarray(vel, dtype=float)
    return Trajectories(frame[o], frame[o] / fps, agent[o], pos[o], vel[o], fps, "test")


def test_finite_difference_quadratic_uneven_steps_is_exact_inside():
    t = np.array([0.0, 0.1, 0.3, 0.6, 1.0])
    pos = np.stack([t**2, 3 * t], axis=1)
    v = finite_difference_velocity(np.arange(5), t, np.zeros(5, dtype=np.int64), pos)
    np.testing.assert_allclose(v[1:-1, 0], 2 * t[1:-1])
    np.testing.assert_allclose(v[:, 1], 3.0)
    np.testing.assert_allclose(v, np.gradient(pos, t, axis=0))


def test_finite_difference_agents_interleaved_and_single():
    frame = np.array([0, 0, 1, 1, 2, 5])
    agent = np.array([1, 2, 1, 2, 1, 3])
    t = frame / 10.0
    pos = np.array([[0, 0], [0, 0], [1, 0], [0, 2], [2, 0], [7, 7]], dtype=float)
    v = finite_difference_velocity(frame, t, agent, pos)
    np.testing.assert_allclose(v, [[10, 0], [0, 20], [10, 0], [0, 20], [10, 0], [0, 0]])


def test_finite_difference_errors():
    with pytest.raises(ShapeError):
        finite_difference_velocity(np.arange(3), np.zeros(2), np.zeros(3, dtype=np.int64), np.zeros((3, 2)))
    with pytest.raises(ShapeError, match="strictly increase"):
        finite_difference_velocity(np.arange(2), np.zeros(2), np.zeros(2, dtype=np.int64), np.zeros((2, 2)))


def test_resample_linear_known_answer():
    tr = _table([0, 4], [1, 1], [[0, 0], [4, 0]], fps=10.0, vel=[[10, 0], [10, 0]])  # 0.4 s apart
    r = resample(tr, 5.0)
    np.testing.assert_array_equal(r.frame, [0, 1, 2])
    np.testing.assert_allclose(r.t, [0.0, 0.2, 0.4])
    np.testing.assert_allclose(r.pos[:, 0], [0, 2, 4])
    np.testing.assert_allclose(r.vel[:, 0], 10)
    assert r.fps == 5.0


def test_resample_skips_long_gaps():
    tr = _table([0, 1, 30, 31], [1] * 4, [[0, 0], [1, 0], [30, 0], [31, 0]], fps=10.0)
    r = resample(tr, 10.0, max_gap_s=1.0)
    np.testing.assert_array_equal(r.frame, [0, 1, 30, 31])
    assert len(resample(tr, 10.0, max_gap_s=5.0)) == 32
    with pytest.raises(InputError):
        resample(tr, 0.0)


def test_resample_real_identity_and_eth():
    tr = load_hermes(RAW / "HERMES/Corridor-1D/uo-050-180-180.txt")
    r = resample(tr, 16.0)  # the file's own clock: the same table
    np.testing.assert_array_equal(r.frame, tr.frame)
    np.testing.assert_allclose(r.pos, tr.pos)
    tr = load_eth(RAW / "ETH/seq_eth/obsmat.txt")
    r = resample(tr, 2.5)  # ETH frame ids drift in phase (780 + 6k, then 3 and 5 mod 6): +-1 tick per track
    counts_in, counts_out = np.bincount(tr.agent_id), np.bincount(r.agent_id, minlength=tr.agent_id.max() + 1)
    assert np.all(np.abs(counts_in - counts_out) <= 1)
    up = resample(tr, 10.0)
    assert len(up.agents) == len(tr.agents)
    assert 3.5 * len(tr) < len(up) < 4.0 * len(tr)


def test_temporal_split_known_answer():
    tr = _table(np.arange(11), np.zeros(11, dtype=np.int64), np.zeros((11, 2)))
    train, test = temporal_split(tr, 0.7)
    np.testing.assert_array_equal(train.frame, np.arange(7))
    np.testing.assert_array_equal(test.frame, np.arange(7, 11))
    assert split_frame(tr, 0.7) == pytest.approx(7.0)
    for bad in (0.0, 1.0, 1.5):
        with pytest.raises(InputError):
            temporal_split(tr, bad)


@pytest.mark.parametrize("path", ["ETH/seq_eth/obsmat.txt", "HERMES/Corridor-1D/uo-180-180-180.txt"],
                         ids=["eth", "hermes"])
def test_temporal_split_real_proportions(path):
    tr = load_eth(RAW / path) if path.startswith("ETH") else load_hermes(RAW / path)
    train, test = temporal_split(tr, 0.7)
    assert len(train) + len(test) == len(tr)
    assert train.frame.max() < test.frame.min()
    span = tr.frame.max() - tr.frame.min()
    cut = tr.frame.min() + 0.7 * span
    assert train.frame.max() < cut <= test.frame.min()
    assert 0.3 < len(train) / len(tr) < 0.9  # seq_eth: 49 % of rows (busier at the end)


def test_protocol_split_three_parts_by_time():
    """Train / validation / test are disjoint, cover the table, keep their order in time, and with
    no validation part train and test are temporal_split's."""
    import numpy as np

    from socialfg.config import DataConfig
    from socialfg.data import evaluation_part, load_scene, protocol_split, temporal_split, training_part

    traj = load_scene(RAW / "HERMES/Corridor-1D/uo-180-180-180.txt").trajectories
    tr, va, te = protocol_split(traj, 0.7, 0.1)
    assert len(tr) + len(va) + len(te) == len(traj) and len(va) > 0
    assert tr.frame.max() < va.frame.min() and va.frame.max() < te.frame.min()
    t70, test = temporal_split(traj, 0.7)
    np.testing.assert_array_equal(te.frame, test.frame)  # the test part does not move
    t60, _ = temporal_split(traj, 0.6)
    np.testing.assert_array_equal(tr.frame, t60.frame)
    tr0, va0, te0 = protocol_split(traj, 0.7, 0.0)
    assert len(va0) == 0
    np.testing.assert_array_equal(tr0.frame, t70.frame)
    cfg = DataConfig(validation_fraction=0.1)
    np.testing.assert_array_equal(training_part(traj, cfg).frame, tr.frame)
    np.testing.assert_array_equal(evaluation_part(traj, cfg, "validation").frame, va.frame)
    with pytest.raises(InputError, match="data.validation_fraction"):
        protocol_split(traj, 0.7, 0.7)
    with pytest.raises(InputError, match="validation_fraction > 0"):
        evaluation_part(traj, DataConfig(validation_fraction=0.0), "validation")
    # the default protocol holds out 15 %: validation_part is what the gate is fitted on
    from socialfg.data import validation_part

    d = DataConfig()
    assert d.validation_fraction == 0.15
    np.testing.assert_array_equal(validation_part(traj, d).frame, protocol_split(traj, 0.7, 0.15)[1].frame)
    assert len(validation_part(traj, DataConfig(validation_fraction=0.0))) == 0


def test_nested_tuning_split_never_reads_the_test_part():
    """The nested tuning table ends before the test part, and its own protocol scores 55-70 % of
    the recording (learn 0-40 %, gate 40-55 %)."""
    import numpy as np

    from socialfg.config import DataConfig
    from socialfg.data import evaluation_part, load_scene, nested_tuning_split, split_frame, training_part, validation_part

    traj = load_scene(RAW / "HERMES/Corridor-1D/uo-180-180-180.txt").trajectories
    cfg = DataConfig()  # 0.7 / 0.15
    head, data = nested_tuning_split(traj, cfg)
    cut = lambda f: split_frame(traj, f)  # noqa: E731
    assert head.frame.max() < cut(0.7) and head.frame.min() == traj.frame.min()
    tr, va, sc = training_part(head, data), validation_part(head, data), evaluation_part(head, data)
    span = traj.frame.max() - traj.frame.min()
    assert abs(tr.frame.max() - cut(0.40)) <= 0.01 * span
    assert abs(va.frame.min() - cut(0.40)) <= 0.01 * span and abs(va.frame.max() - cut(0.55)) <= 0.01 * span
    assert abs(sc.frame.min() - cut(0.55)) <= 0.01 * span and sc.frame.max() < cut(0.7)
    assert not np.isin(sc.frame, evaluation_part(traj, cfg).frame).any()
    with pytest.raises(InputError, match="nested tuning"):
        nested_tuning_split(traj, DataConfig(validation_fraction=0.0))
