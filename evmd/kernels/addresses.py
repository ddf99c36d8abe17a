"""The World by address, for the event handlers that are not inlined (issue 15).

numba passes an array to a compiled function as its whole descriptor (data pointer, shape,
strides, item size, owner: 9 words for a 2-D array) and a namedtuple member by member, and
beyond the first few words all of it goes through the stack: every call of the lists'
prediction copied ~100 words (its nine arrays and the Params), at 1.75 calls per event
(under valgrind 505 of the event loop's 667 instructions per event touched the stack;
docs/performance.md, "Call overhead"). So the handlers take ``Addresses`` instead: each
World array as its address and sizes as ints, one word each, packed by ``of(w)`` in the
loop (inlined: nothing is copied) and turned back into the World inside the handler by
``world(a)``: views of the same memory with the same layout (_jit.array_at), so a handler's
code reads the arrays as before.

Every World array is C-contiguous (model/setup.py, layout.rows); ``address`` refuses at
compile time an array whose numba type does not say so, and ``world`` rebuilds the derived
views (link, pif) as layout.DERIVED_ARRAYS does.
"""

from collections import namedtuple

import numpy as np
from numba import types
from numba.core.errors import TypingError
from numba.extending import overload

from ._jit import array_at, kernel
from .layout import LINKS, NE, NF, NI, World

Addresses = namedtuple(
    "Addresses",
    ["pf", "pe", "pi", "cal", "head", "large_ids", "force", "counters", "accum", "pairs",
     "nb", "nbl",  # addresses of World's own arrays (not the views link, pif)
     "n", "ncal", "ncells", "nlarge", "nforce", "ncounters", "naccum", "nspecies", "cap",
     "lcap"],  # their sizes
)


def address(arr):
    """Address of a C-contiguous array's data (in kernels only)."""
    raise NotImplementedError("address is for kernels")


# not inline="always": inlined at numba's IR level into the event loop, this overload made
# the intruder's list walk (nlist._build_large, its visitor) go wrong (numba 0.68; the naive
# shadowing of tests/test_nlist.py found it); as a call LLVM inlines it all the same
@overload(address)
def _address(arr):
    if not (isinstance(arr, types.Array) and arr.layout == "C"):
        raise TypingError(f"address: a C-contiguous array is needed, not {arr}")
    return lambda arr: arr.ctypes.data


@kernel(inline=True)
def of(w):
    """The World ``w`` as Addresses (its arrays stay where they are)."""
    return Addresses(
        address(w.pf), address(w.pe), address(w.pi), address(w.cal), address(w.head),
        address(w.large_ids), address(w.force), address(w.counters), address(w.accum),
        address(w.pairs), address(w.nb), address(w.nbl),
        w.pf.shape[0], w.cal.shape[0], w.head.shape[0], w.large_ids.shape[0],
        w.force.shape[0], w.counters.shape[0], w.accum.shape[0], w.pairs.shape[0],
        w.nb.shape[1], w.nbl.shape[1])


@kernel(inline=True)
def world(a):
    """The World at Addresses ``a``: views of the arrays ``of`` packed."""
    pf = array_at(a.pf, (a.n, NF), np.float64)
    pi = array_at(a.pi, (a.n, NI), np.int32)
    return World(
        pf=pf,
        pe=array_at(a.pe, (a.n, NE), np.float64),
        pi=pi,
        cal=array_at(a.cal, (a.ncal,), np.float64),
        head=array_at(a.head, (a.ncells,), np.int64),
        link=array_at(a.pf, (a.n, 2 * NF), np.int32)[:, 2 * LINKS:2 * LINKS + 2],
        large_ids=array_at(a.large_ids, (a.nlarge,), np.int64),
        force=array_at(a.force, (a.nforce, 2), np.float64),
        counters=array_at(a.counters, (a.ncounters,), np.int64),
        accum=array_at(a.accum, (a.naccum,), np.float64),
        pairs=array_at(a.pairs, (a.nspecies, a.nspecies), np.int64),
        nb=array_at(a.nb, (a.n, a.cap), np.int32),
        nbl=array_at(a.nbl, (a.nlarge, a.lcap), np.int32),
        pif=array_at(a.pi, (a.n, NI), np.float32),
    )
