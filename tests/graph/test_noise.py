import gtsam
import numpy as np
import pytest

from socialfg.errors import ConfigError, InputError
from socialfg.graph.config import GraphConfig
from socialfg.graph.noise import detection_noise, motion_noise, motion_psd, tie_floor_noise, wnoa_covariance


def test_wnoa_known_entries_and_spd():
    qc, dt = 0.5, 0.4
    q = wnoa_covariance(qc, dt)
    assert q.shape == (4, 4)
    np.testing.assert_allclose(np.diag(q), qc * np.array([dt**3 / 3, dt**3 / 3, dt, dt]))
    assert q[0, 2] == pytest.approx(qc * dt**2 / 2) and q[1, 3] == pytest.approx(qc * dt**2 / 2)
    assert q[0, 1] == 0 and q[0, 3] == 0 and q[2, 3] == 0
    np.testing.assert_array_equal(q, q.T)
    assert np.all(np.linalg.eigvalsh(q) > 0)


def test_motion_noise_matches_gtsam_wnoa_factor():
    cfg = GraphConfig(motion_qc=0.7)
    dt = 0.1
    factor = gtsam.WnoaMotionFactorPoint2(
        gtsam.StateData(1, 2, 0.0), gtsam.StateData(3, 4, dt), motion_psd(cfg)
    )
    np.testing.assert_allclose(motion_noise(cfg, dt).covariance(), factor.noiseModel().covariance(), rtol=1e-12)


@pytest.mark.parametrize("dt", [0.0, -0.1, float("nan")])
def test_motion_noise_bad_dt(dt):
    with pytest.raises(InputError):
        motion_noise(GraphConfig(), dt)


@pytest.mark.parametrize("robust", ["huber", "cauchy"])
def test_detection_noise_is_robust(robust):
    cfg = GraphConfig(robust=robust, detection_sigma_m=0.2)
    model = detection_noise(cfg)
    assert isinstance(model, gtsam.noiseModel.Robust)
    assert model.dim() == 2
    # near zero both are quadratic: 0.1 sigma costs (0.1)^2 / 2 = 0.005 as for a Gaussian
    assert model.loss(model.squaredMahalanobisDistance(np.array([0.02, 0.0]))) == pytest.approx(0.005, rel=0.01)
    # an outlier 10 sigmas away costs far less than the Gaussian 50
    assert model.loss(model.squaredMahalanobisDistance(np.array([2.0, 0.0]))) < 20


def test_detection_noise_none_is_gaussian():
    model = detection_noise(GraphConfig(robust="none", detection_sigma_m=0.2))
    np.testing.assert_allclose(model.sigmas(), [0.2, 0.2])


def test_tie_floor_noise():
    np.testing.assert_allclose(tie_floor_noise(GraphConfig(tie_floor_sigma_m=3.0)).sigmas(), [3.0, 3.0])


@pytest.mark.parametrize("change", [{"robust": "tukey"}, {"detection_sigma_m": 0.0}, {"lm_max_iter": 2.5},
                                    {"motion_qc": float("inf")}], ids=["robust", "sigma", "iter", "qc"])
def test_graph_config_rejects(change):
    with pytest.raises(ConfigError, match="graph\\."):
        GraphConfig(**change)
