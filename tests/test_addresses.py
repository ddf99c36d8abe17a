"""kernels/addresses.py: the World handed to a non-inlined kernel as addresses and sizes, and
_jit.by_ref: the Params as one pointer.

The handlers read the World through views rebuilt from the addresses (_jit.array_at): each
view must be the original array, same shape and same memory, written through as well as read,
and an array that is not C-contiguous must be refused when the kernel compiles (its address
and row length alone would describe other memory). A ParamsRef must read every field as the
Params it was made from, with the same type (bool, int, float), also in a kernel it is
passed to, and be made only where the frame it points into outlives its uses.
"""

import ast
from pathlib import Path

import numba
import numpy as np
import pytest
from numba.core.errors import TypingError

from evmd.kernels import addresses, engine
from evmd.kernels import layout as L
from evmd.kernels._jit import _OPTS, by_ref
from tests.conftest import make_sim
from tests.test_engine_exact import _random_small_system


@numba.njit(**_OPTS)
def _touch(w, row):
    """Through the rebuilt World: add 1 to element [row, -1] (or [-1]) of every array."""
    v = addresses.world(addresses.of(w))
    v.pf[row, L.NF - 1] += 1.0
    v.pe[row, L.NE - 1] += 1.0
    v.pi[row, L.NI - 1] += 1
    v.cal[v.cal.shape[0] - 1] += 1.0
    v.head[v.head.shape[0] - 1] += 1
    v.link[row, 1] += 1
    v.force[v.force.shape[0] - 1, 1] += 1.0
    v.counters[v.counters.shape[0] - 1] += 1
    v.accum[v.accum.shape[0] - 1] += 1.0
    v.pairs[v.pairs.shape[0] - 1, v.pairs.shape[1] - 1] += 1
    v.nb[row, v.nb.shape[1] - 1] += 1
    v.nbl[v.nbl.shape[0] - 1, v.nbl.shape[1] - 1] += 1
    return (v.pf.shape, v.pe.shape, v.pi.shape, v.cal.shape, v.head.shape, v.link.shape,
            v.large_ids.shape, v.force.shape, v.counters.shape, v.accum.shape, v.pairs.shape,
            v.nb.shape, v.nbl.shape, v.pif.shape, v.pif[row, L.NB_R], v.large_ids[0])


def test_the_rebuilt_world_is_the_world(rng):
    st = _random_small_system(rng, 30, "periodic", True, 0.3)
    sim = make_sim(st, run={"neighbour_search": "lists", "neighbour_shell": 0.5})
    w = sim.loop.world
    assert w.nb.shape[1] > 0 and w.nbl.shape == (1, w.nbl.shape[1]) and w.nbl.shape[1] > 0
    before = {k: np.array(a, copy=True) for k, a in w._asdict().items()}
    row = 7
    shapes = _touch(w, row)
    names = ["pf", "pe", "pi", "cal", "head", "link", "large_ids", "force", "counters",
             "accum", "pairs", "nb", "nbl", "pif"]
    for name, shape in zip(names, shapes):
        assert tuple(shape) == getattr(w, name).shape, name
    assert shapes[-2] == w.pif[row, L.NB_R] and shapes[-1] == w.large_ids[0]
    # each write landed in the original array's element, nowhere else
    last = {"pf": (row, -1), "pe": (row, -1), "pi": (row, -1), "cal": (-1,), "head": (-1,),
            "force": (-1, 1), "counters": (-1,), "accum": (-1,), "pairs": (-1, -1),
            "nb": (row, -1), "nbl": (-1, -1)}
    for name, idx in last.items():
        if name == "pf":  # link[row, COUNT] lives in pf's LINKS column: checked below
            continue
        expect = before[name].copy()
        expect[idx] += 1
        assert np.array_equal(getattr(w, name), expect, equal_nan=True), name
    assert w.link[row, 1] == before["link"][row, 1] + 1
    assert w.pf[row, L.NF - 1] == before["pf"][row, L.NF - 1] + 1.0


def test_an_array_that_is_not_contiguous_is_refused():
    @numba.njit(**_OPTS)
    def addr(a):
        return addresses.address(a)

    a = np.zeros((4, 8))
    assert addr(a) == a.ctypes.data
    with pytest.raises(TypingError, match="C-contiguous"):
        addr(a[:, ::2])


def _kinds():
    """The Python type of each Params field, as model/setup.py makes them."""
    st = _random_small_system(np.random.default_rng(3), 30, "periodic-x", True, 0.3)
    return {f: type(v) for f, v in zip(L.Params._fields, make_sim(st).prm)}


def _fields_reader():
    """A kernel (not inlined) returning every field of its argument, read as attributes."""
    body = ", ".join(f"p.{f}" for f in L.Params._fields)
    scope = {}
    exec(f"def read(p):\n    return ({body},)\n", scope)
    return numba.njit(**_OPTS)(scope["read"])


def test_params_by_reference_read_as_the_params():
    kinds = _kinds()
    read = _fields_reader()

    @numba.njit(**_OPTS)
    def through_ref(prm):
        return read(by_ref(prm))

    # distinct values in every field (bools alternating), so a field read from the wrong
    # slot, or a bool in the wrong representation, shows
    vals, flag = [], True
    for k, f in enumerate(L.Params._fields):
        kind = kinds[f]
        if kind is bool:
            vals.append(flag)
            flag = not flag
        else:
            vals.append(kind(k + 1) + (0.5 if kind is float else 0))
    prm = L.Params(*vals)
    assert sum(isinstance(v, bool) for v in prm) >= 2
    got = through_ref(prm)
    assert got == read(prm) == tuple(prm)
    for f, a, b in zip(L.Params._fields, got, prm):
        assert type(a) is type(b), f


def test_by_ref_only_in_the_loop_entry_points():
    """A ParamsRef points into the frame of the kernel that made it: by_ref is called only
    where that frame outlives every use, the two event loops' entry points, which hand it to
    scheduler.advance (and the handlers below it) and return nothing of it."""
    calls = []
    for path in sorted(Path(engine.__file__).parent.parent.rglob("*.py")):
        tree = ast.parse(path.read_text())
        for fn in ast.walk(tree):
            if not isinstance(fn, ast.FunctionDef):
                continue
            for node in ast.walk(fn):
                if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                        and node.func.id == "by_ref"):
                    calls.append((path.name, fn.name))
    assert sorted(calls) == [("engine.py", "advance"), ("nlist.py", "advance")]
    for mod in ("engine.py", "nlist.py"):
        src = (Path(engine.__file__).parent / mod).read_text()
        assert "return scheduler.advance(w, by_ref(prm)," in src, mod
