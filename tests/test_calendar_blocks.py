"""The block calendar (kernels/blocks.py) pops exactly as the tournament tree (calendar.py).

Both calendars get the same keys and the same updates; at every step the earliest event
(particle and time) must be the same, ties included (the lower index first), and the block
calendar's runner-up (the engine's next-event hint, which looks into the current block only)
must be the second earliest of a naive sort by (time, index), passing over an excluded
particle, or none when that one is in a later block. Keys come from a coarse grid (many
ties), with +inf (nothing scheduled), keys in the past of the current block, keys far beyond
the ring (the overflow) and beyond exact block counting, and rebuilds in between (an epoch
rebase shifts every key).
"""

import numpy as np
import pytest

from evmd.kernels import blocks, calendar


def _naive_order(keys):
    idx = np.arange(len(keys))
    fin = np.isfinite(keys)
    return idx[fin][np.lexsort((idx[fin], keys[fin]))]


class Pair:
    def __init__(self, keys, per_block, horizon, capacity=None):
        self.n = n = len(keys)
        self.per_block, self.horizon = per_block, horizon
        self.cal = calendar.from_keys(keys)
        self.b = blocks.new(n, capacity)
        blocks.keys(self.b)[:] = keys
        blocks.rebuild(self.b, per_block, horizon)
        self.keys = np.array(keys, dtype=float)

    def update(self, i, k):
        self.keys[i] = k
        calendar.update(self.cal, i, k)
        blocks.update(self.b, i, k)

    def rebuild(self, shift):
        self.keys = self.keys - shift
        calendar.fill(self.cal, self.keys)
        blocks.keys(self.b)[:] = self.keys
        blocks.rebuild(self.b, self.per_block, self.horizon)

    def check_top(self, exclude):
        i, t = blocks.peek(self.b)
        ti, tt = calendar.top(self.cal)
        order = _naive_order(self.keys)
        if len(order) == 0:
            assert (i, t) == (-1, np.inf) and tt == np.inf
            return -1, np.inf
        assert (i, t) == (ti, tt) == (order[0], self.keys[order[0]])
        rest = [j for j in order[1:] if j != exclude]
        second = blocks.runner_up(self.b, i, exclude)
        if second >= 0 or not rest:
            assert second == (rest[0] if rest else -1)
        else:  # the second earliest is not in the current block
            b = self.b
            assert (self.keys[rest[0]] - b[blocks.T0]) * b[blocks.INV_W] >= b[blocks.CUR] + 1
        return i, t


@pytest.mark.parametrize("n", [1, 2, 3, 7, 64, 500])
@pytest.mark.parametrize("per_block", [0.5, 4.0, 64.0])
def test_random_updates_pop_as_the_tree(n, per_block):
    rng = np.random.default_rng(n + int(per_block * 10))
    grid = np.array([0.0, 0.25, 0.5, 0.5, 1.0, 2.0, 40.0, np.inf])
    pair = Pair(rng.choice(grid[:-1], n) + rng.choice([0.0, 0.125], n), per_block, 2.0,
                capacity=3)
    now = 0.0
    for step in range(30 * n + 200):
        exclude = int(rng.integers(-1, n))
        i, t = pair.check_top(exclude)
        if i < 0:
            pair.update(int(rng.integers(n)), now + 1.0)
            continue
        now = t
        # the popped particle, a partner, and now and then any particle (past keys too)
        pair.update(i, now + rng.choice(grid))
        if rng.random() < 0.7:
            pair.update(int((i + rng.integers(1, 9)) % n), now + rng.choice(grid))
        if rng.random() < 0.1:
            pair.update(int(rng.integers(n)), now + rng.choice([-0.5, 0.0, 0.25, 1e6]))
        if step % 97 == 96:
            pair.rebuild(now)
            now = 0.0


@pytest.mark.parametrize("n", [100, 2000])
def test_engine_pattern_pops_as_the_tree(n):
    """bench_blocks.py's pattern (exponential delays, partners 1-8 labels away), with
    the delays rounded to 2^-6 so that equal times are common."""
    rng = np.random.default_rng(7)
    q = 2.0 ** -6
    pair = Pair(np.round(rng.exponential(1.0, n) / q) * q, blocks.PER_BLOCK, blocks.HORIZON)
    for step in range(20 * n):
        i, t = pair.check_top(-1 if step % 2 else int((step * 31) % n))
        pair.update(i, t + np.round(rng.exponential(1.0) / q) * q)
        if rng.random() < 0.7:
            pair.update(int((i + rng.integers(1, 9)) % n),
                        t + np.round(rng.exponential(1.0) / q) * q)
        if step % 5000 == 4999:
            pair.rebuild(t)


def test_start_path_clear_updates_rebuild():
    """The engine's start: clear, one update per particle (filed in the overflow until the
    rebuild), then a rebuild; and the rebase: keys set without filing, then a rebuild."""
    n = 300
    rng = np.random.default_rng(3)
    keys = np.round(rng.exponential(1.0, n) * 8) / 8
    pair = Pair(np.full(n, np.inf), blocks.PER_BLOCK, blocks.HORIZON)
    blocks.clear(pair.b)
    for i in range(n):
        pair.update(i, keys[i])
    assert pair.b[blocks.NFIN] == n
    blocks.rebuild(pair.b, blocks.PER_BLOCK, blocks.HORIZON)
    for step in range(3 * n):
        i, t = pair.check_top(-1)
        pair.update(i, t + np.round(rng.exponential(1.0) * 8) / 8)
    for i in range(n):
        pair.keys[i] -= t
        blocks.set_key_only(pair.b, i, pair.keys[i])
    calendar.fill(pair.cal, pair.keys)
    blocks.rebuild(pair.b, blocks.PER_BLOCK, blocks.HORIZON)
    for step in range(3 * n):
        i, t = pair.check_top(int(rng.integers(n)))
        pair.update(i, t + np.round(rng.exponential(1.0) * 8) / 8)


def test_keys_beyond_exact_block_counting():
    """Keys whose block number passes 2^52 (no longer counted exactly in a float) wait in the
    overflow; when only they are left, the calendar rebuilds itself around them
    (blocks._skip_to_overflow). Here they are all equal after rounding: ties by index."""
    n = 40
    pair = Pair(np.linspace(0.0, 1.0, n), blocks.PER_BLOCK, blocks.HORIZON)
    for step in range(8 * n):
        i, t = pair.check_top(step % n)
        pair.update(i, t + (1e20 if step % 3 else 0.01))
