import gtsam
import numpy as np
import pytest

from socialfg.errors import InputError
from socialfg.graph.keys import MAX_AGENT, SLOTS_PER_AGENT, format_key, u_key, unpack_key, v_key, x_key


@pytest.mark.parametrize("builder,letter", [(x_key, "x"), (v_key, "v"), (u_key, "u")], ids=["x", "v", "u"])
@pytest.mark.parametrize("agent,k", [(0, 0), (3, 7), (12345, 999), (MAX_AGENT - 1, SLOTS_PER_AGENT - 1)])
def test_round_trip(builder, letter, agent, k):
    assert unpack_key(builder(agent, k)) == (letter, agent, k)


def test_keys_are_gtsam_symbols():
    assert x_key(2, 5) == gtsam.symbol_shorthand.X(2005)
    assert v_key(2, 5) == gtsam.symbol_shorthand.V(2005)
    assert u_key(2, 5) == gtsam.symbol_shorthand.U(2005)


def test_keys_are_unique():
    keys = {b(a, k) for b in (x_key, v_key, u_key) for a in range(30) for k in range(0, 1000, 37)}
    assert len(keys) == 3 * 30 * len(range(0, 1000, 37))


def test_numpy_integers_accepted():
    assert x_key(np.int64(4), np.int32(2)) == x_key(4, 2)


@pytest.mark.parametrize("agent,k", [(-1, 0), (0, -1), (0, SLOTS_PER_AGENT), (MAX_AGENT, 0)])
def test_out_of_range_raises(agent, k):
    with pytest.raises(InputError):
        x_key(agent, k)


def test_non_integer_raises():
    with pytest.raises(InputError):
        x_key(1.5, 0)


def test_foreign_key():
    key = gtsam.symbol_shorthand.L(3)
    with pytest.raises(InputError):
        unpack_key(key)
    assert format_key(key) == gtsam.DefaultKeyFormatter(key)
    assert format_key(u_key(3, 7)) == "u[agent=3,k=7]"
