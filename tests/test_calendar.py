"""The event calendar (kernels/calendar.py) against a rebuilt tree and a naive minimum.

After any sequence of ``update`` calls the tree must be the one ``build`` makes from the same
leaf times, node for node (the early stop of the climb and its tie rule, the left child wins,
included), and its root the earliest leaf with the lowest index among equal times (numpy's
argmin, the naive reference). Keys are drawn from a few values so that ties are frequent,
with +inf among them (no event scheduled).
"""

import numpy as np
import pytest

from evmd.kernels import calendar


@pytest.mark.parametrize("n", [1, 2, 3, 7, 64, 1000])
def test_updates_give_the_tree_build_makes_and_the_naive_minimum(n):
    rng = np.random.default_rng(n)
    values = np.array([0.5, 1.0, 1.0, 2.0, np.inf])
    cal = calendar.new(n)
    keys = rng.choice(values, size=n)
    for i in range(n):
        calendar.set_leaf(cal, i, keys[i])
    calendar.build(cal, n)
    for step in range(20 * n + 50):
        i = int(rng.integers(n))
        keys[i] = rng.choice(values) if step % 3 else rng.random()
        calendar.update(cal, i, keys[i])
        if step % 7 == 0 or step > 20 * n:
            ref = cal.copy()
            calendar.build(ref, n)
            np.testing.assert_array_equal(cal, ref)
            who, t = calendar.top(cal)
            assert t == keys.min()
            if np.isfinite(t):
                assert who == int(np.argmin(keys))
