"""The paper's observables as the collapse guard's t_c -> 0 (issue 17, item 5), on the output
of docs/scripts/guard_convergence.py.

DIR is $EVMD_GUARD_OUT, else ./guard-study. The tests call the script's studies with 16
members per t_c in both (``$EVMD_GUARD_MEMBERS`` = "FRONT,MOBILITY" to change it), which read
the finished members and run what is missing (about 15 minutes on 2 cores from nothing, less
on top of the script's default 4 and 8 members: a campaign grows in place;
docs/robustness.md, "Convergence as t_c -> 0"), so these are `-m validation`:

    EVMD_GUARD_OUT=guard-study python -m pytest -m validation tests/test_guard_convergence.py

Successive t_c must agree within 3 combined sem, (b - a)/sqrt(sem_a^2 + sem_b^2), and the
guarded fraction must fall with t_c.

Why 16 members and not the script's default 4 for the front: with 4 members V_br/V_cm
(edge>0.5) moved by 5.9 combined sem from t_c = 1e-4 to 3e-5 (0.351 +- 0.0019 to
0.366 +- 0.0017), which is what a test at 4 members would report. Those 4 members are the
first 4 of the 16 (same seeds), and their 4 differences happen to be +0.014 to +0.017 while
the other 12 scatter from -0.016 to +0.010: at 16 members the shift is +0.9 combined sem
(+1.0 paired) and every front observable agrees within 1.2 sem. Four members underestimate
the spread (the 1e-4 ratio: standard deviation 0.0038 over 4, 0.0080 over 16). The threshold
is the same; the sems it is measured in are reliable.
"""

from __future__ import annotations

import importlib.util
import math
import os
from pathlib import Path

import pytest

pytestmark = [pytest.mark.validation,
              pytest.mark.filterwarnings("ignore::DeprecationWarning")]

OUT = Path(os.environ.get("EVMD_GUARD_OUT", "guard-study"))
MEMBERS = tuple(int(k) for k in os.environ.get("EVMD_GUARD_MEMBERS", "16,16").split(","))
SCRIPT = Path(__file__).resolve().parents[1] / "docs" / "scripts" / "guard_convergence.py"


def _script():
    spec = importlib.util.spec_from_file_location("guard_convergence", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def gc():
    return _script()


@pytest.fixture(scope="module")
def front(gc):
    return gc.front_study(OUT, MEMBERS[0], progress=False)


@pytest.fixture(scope="module")
def mobility(gc):
    return gc.mobility_study(OUT, MEMBERS[-1], progress=False)


def _assert_within(result, name, k=3.0):
    rows = result["rows"]
    assert all(name in r and r["members"] >= 2 for r in rows), (name, rows)
    for a, b, s in result["shifts"][name]["pairs"]:
        assert math.isfinite(s) and abs(s) <= k, (name, a, b, s, [r[name] for r in rows])


@pytest.mark.parametrize("name", ["V_cm moments>0.1", "V_cm edge>0.5",
                                  "V_br/V_cm moments>0.1", "V_br/V_cm edge>0.5",
                                  "compaction after"])
def test_front_observables_agree_between_successive_tc(front, name):
    """Sec. 4.1 at F = 500: V_cm, V_br/V_cm (moments>0.1 and edge>0.5) and the compaction
    after the reflection agree within 3 combined sem between successive t_c = 1e-4, 3e-5,
    1e-5, 1e-6."""
    _assert_within(front, name)


def test_intruder_velocity_agrees_between_successive_tc(mobility):
    """Sec. 4.2 at eta = 0.8, F = 100: the intruder velocity agrees within 3 combined sem
    between successive t_c = 1e-4, 1e-5, 1e-6."""
    _assert_within(mobility, "intruder velocity")


@pytest.mark.parametrize("study", ["front", "mobility"])
def test_guarded_fraction_falls_with_tc(study, request):
    """The guard makes fewer collisions elastic at every smaller t_c."""
    rows = request.getfixturevalue(study)["rows"]
    g = [r["guarded fraction"]["mean"] for r in rows]
    assert all(b < a for a, b in zip(g, g[1:])), g
