"""Refactoring keeps every trajectory bitwise: fixed-seed runs against reference digests.

The digests in tests/data/golden_digests.json were made by evmd at commit fe9c7b7 (before the
modules were grouped and the Simulation split; the command is in tests/golden_cases.py). They
cover the run-directory path (`evmd run`: observables, final state, trajectory frames) and the
in-memory Simulation path, for force kicks on a pulled intruder (periodic-x, friction), pair
kicks (periodic, gamma = 0), walls (inelastic walls, friction) and two compressed dense start
states (Lubachevsky-Stillinger growth loop and equilibration; "dense_large", N = 1000 at
eta 0.8, was added with digests made at ba71039, when the one event loop of
kernels/scheduler.py replaced the growth's fork of it: the small case had not seen a change
in the last bit of the growth's stored event times that the large one catches). These cases
pin run.neighbour_search = "cells" (tests/golden_cases.py); "dense_lists" and
"intruder_lists" run the same dense and intruder cases on the neighbour lists, with digests
made when the lists became the default at eta >= 0.6. Any change to the arithmetic of
the event loop, the start states, the seeding or the sampling changes a digest. The kernels
use no fastmath, so the digests are those of IEEE double arithmetic on x86-64; a different
libm (exp/log1p) could change them on another platform.
"""

import json
from pathlib import Path

import pytest

from tests.golden_cases import CASES, digests

REFERENCE = json.loads((Path(__file__).parent / "data" / "golden_digests.json").read_text())


@pytest.fixture(scope="module")
def measured(tmp_path_factory):
    return digests(tmp_path_factory.mktemp("golden"))


@pytest.mark.parametrize("case", sorted(CASES))
def test_runs_are_bitwise_those_of_the_reference_code(measured, case):
    assert measured[case] == REFERENCE[case]
