"""Known answers for paper Eq. 1 (eq:social-tie)."""
import numpy as np
import pytest

from socialfg.errors import ShapeError
from socialfg.ties import social_tie


@pytest.mark.parametrize(
    "heading, pos_j, expected",
    [
        (np.pi / 2, (1.0, 0.0), (0.0, -1.0)),  # facing +y, neighbour at +x world: on its right
        (0.0, (2.0, 0.5), (2.0, 0.5)),  # facing +x: world = local
        (np.pi, (-1.0, 0.0), (1.0, 0.0)),  # facing -x, neighbour at -x: straight ahead
        (-np.pi / 2, (0.0, -3.0), (3.0, 0.0)),  # facing -y, neighbour at -y: ahead
    ],
    ids=["facing+y-right", "identity", "facing-x-ahead", "facing-y-ahead"],
)
def test_social_tie_known_answers(heading, pos_j, expected):
    d = social_tie(np.zeros((1, 2)), np.array([heading]), np.array([pos_j]))
    np.testing.assert_allclose(d, [expected], atol=1e-12)


def test_social_tie_translation_and_norm():
    rng = np.random.default_rng(0)
    pi, pj = rng.normal(size=(50, 2)), rng.normal(size=(50, 2))
    h = rng.uniform(-np.pi, np.pi, 50)
    d = social_tie(pi, h, pj)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), np.linalg.norm(pj - pi, axis=1))
    np.testing.assert_allclose(social_tie(pi + 7.0, h, pj + 7.0), d)


def test_social_tie_shape_error():
    with pytest.raises(ShapeError):
        social_tie(np.zeros((3, 2)), np.zeros(2), np.zeros((3, 2)))
