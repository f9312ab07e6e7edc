"""Communities as connected components of the strong-tie graph, paper §Communities."""
import numpy as np
import pytest

from socialfg.errors import ShapeError
from socialfg.ties import community_velocity, find_communities


def graph(m, edges):
    s = np.zeros((m, m), dtype=bool)
    for i, j in edges:
        s[i, j] = s[j, i] = True
    return s


def test_two_chains_and_an_isolated_node():
    strong = graph(6, [(5, 3), (3, 1), (0, 4)])  # chain 5-3-1, pair 0-4, node 2 alone
    vel = np.array([[1.0, 0.0], [0.0, 1.0], [9.0, 9.0], [0.0, 2.0], [3.0, 0.0], [0.0, 3.0]])
    labels, v = find_communities(strong, vel)
    np.testing.assert_array_equal(labels, [0, 1, 2, 1, 0, 1])  # numbered by first member
    assert labels.dtype == np.int64
    np.testing.assert_allclose(v, [[2.0, 0.0], [0.0, 2.0], [9.0, 9.0]])


def test_one_way_tie_links_the_pair():
    strong = np.zeros((3, 3), dtype=bool)
    strong[2, 0] = True
    labels, v = find_communities(strong, np.ones((3, 2)))
    np.testing.assert_array_equal(labels, [0, 1, 0])
    assert v.shape == (2, 2)


def test_no_ties_and_empty():
    labels, v = find_communities(np.zeros((4, 4), bool), np.arange(8.0).reshape(4, 2))
    np.testing.assert_array_equal(labels, np.arange(4))
    np.testing.assert_allclose(v, np.arange(8.0).reshape(4, 2))
    labels, v = find_communities(np.zeros((0, 0), bool), np.zeros((0, 2)))
    assert labels.shape == (0,) and v.shape == (0, 2)


def test_errors():
    with pytest.raises(ShapeError):
        find_communities(np.zeros((3, 3), bool), np.zeros((4, 2)))
    with pytest.raises(ShapeError):
        community_velocity(np.array([0, 2]), np.zeros((2, 2)), 3)  # community 1 empty
    with pytest.raises(ShapeError):
        community_velocity(np.array([0, 3]), np.zeros((2, 2)), 3)
