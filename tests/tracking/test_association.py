"""Gated Hungarian assignment: known answers."""
import numpy as np
import pytest

from socialfg.errors import ConfigError
from socialfg.tracking.association import associate

EYE = np.broadcast_to(np.eye(2) * 0.01, (3, 2, 2))


def run(tracks, dets, *, gate="distance", S=None, chi2=9.21, dist=0.8):
    tracks = np.asarray(tracks, float).reshape(-1, 2)
    S = EYE[: len(tracks)] if S is None else S
    return associate(tracks, S, np.asarray(dets, float).reshape(-1, 2), gate=gate,
                     gate_chi2=chi2, gate_distance_m=dist)


@pytest.mark.parametrize("gate", ["distance", "mahalanobis"])
def test_nearest_pairs_in_any_order(gate):
    pairs, ut, ud = run([[0, 0], [5, 0]], [[5.1, 0], [0.1, 0]], gate=gate)
    np.testing.assert_array_equal(pairs, [[0, 1], [1, 0]])
    assert pairs.dtype == np.int64 and len(ut) == 0 and len(ud) == 0


@pytest.mark.parametrize("gate", ["distance", "mahalanobis"])
def test_pairs_outside_the_gate_are_forbidden(gate):
    # Track 1 has only a far detection (2 m > 0.8 m; d^2 = 400 > 9.21): both stay unmatched.
    pairs, ut, ud = run([[0, 0], [10, 0]], [[0.05, 0], [12, 0]], gate=gate)
    np.testing.assert_array_equal(pairs, [[0, 0]])
    np.testing.assert_array_equal(ut, [1])
    np.testing.assert_array_equal(ud, [1])


def test_hungarian_beats_greedy_and_maximises_admitted_pairs():
    # Greedy would give track 1 (at 1.0) the detection at 0.6 (0.4 m) and leave track 0 with none.
    pairs, ut, ud = run([[0, 0], [1, 0]], [[0.6, 0], [1.7, 0]], dist=0.8)
    np.testing.assert_array_equal(pairs, [[0, 0], [1, 1]])
    assert len(ut) == 0 and len(ud) == 0


def test_mahalanobis_gate_scales_with_the_innovation_covariance():
    # 0.5 m off: d^2 = 25 with S = 0.01 I (gated out), 2.5 with S = 0.1 I (admitted).
    tight = run([[0, 0]], [[0.5, 0]], gate="mahalanobis", S=np.eye(2)[None] * 0.01)
    loose = run([[0, 0]], [[0.5, 0]], gate="mahalanobis", S=np.eye(2)[None] * 0.1)
    assert len(tight[0]) == 0 and len(loose[0]) == 1


def test_more_detections_than_tracks_and_empty_sides():
    pairs, ut, ud = run([[0, 0]], [[3, 0], [0.1, 0], [-3, 0]])
    np.testing.assert_array_equal(pairs, [[0, 1]])
    np.testing.assert_array_equal(ud, [0, 2])
    pairs, ut, ud = run(np.zeros((0, 2)), [[0, 0]])
    assert pairs.shape == (0, 2) and len(ut) == 0 and list(ud) == [0]
    pairs, ut, ud = run([[0, 0], [1, 1]], np.zeros((0, 2)))
    assert pairs.shape == (0, 2) and list(ut) == [0, 1] and len(ud) == 0


def test_unknown_gate_raises():
    with pytest.raises(ConfigError, match="tracking.gate"):
        run([[0, 0]], [[0, 0]], gate="nearest")
