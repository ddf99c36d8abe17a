"""`evmd paper FIGURE --scale quick`: each figure end to end (campaign on Dask, analysis,
PNG + CSV + result.json), asserting the analysis on the output, not only that files exist.

The quick scale is small (N = 200-400, a few time units, 1-2 members) and tests the pipeline,
not the physics; the physics at medium scale are `-m validation` tests and docs/paper.md.
"""

import csv
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from evmd.cli import app
from evmd.paper import experiment
from evmd.paper.pipeline import make

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def _csv(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_bad_figure_or_scale_is_one_line(tmp_path):
    r = CliRunner().invoke(app, ["paper", "fig9", "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "fig1 | fig2" in r.output and "Traceback" not in r.output
    r = CliRunner().invoke(app, ["paper", "fig3", "--scale", "huge", "--out", str(tmp_path)])
    assert r.exit_code == 2 and "quick | medium | paper" in r.output
    assert not (tmp_path / "o").exists()


@pytest.fixture(scope="module")
def fig3(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    return out, make("fig3", "quick", out, workers=2, progress=False)


def test_fig3_quick_mobility_is_the_weighted_slope_of_the_plotted_points(fig3):
    """The mobility in result.json is the weighted least-squares slope through the origin of
    the plotted v(F) points of its linear regime with the error model's sems s, recomputed
    here from the CSVs: mu = sum(F v / s^2) / sum(F^2 / s^2); its sem is that of the same
    slope of each member's own velocities (fig3_members.csv), std(mu_k)/sqrt(K)."""
    out, res = fig3
    exp = experiment("fig3", "quick")
    assert res["cost"]["runs"] == exp.runs and res["cost"]["cpu_seconds"] > 0
    rows = _csv(out / "quick" / "fig3" / "fig3.csv")
    members = _csv(out / "quick" / "fig3" / "fig3_members.csv")
    assert len(rows) == len(exp.points())
    assert len(members) == exp.runs
    assert all(int(r["members"]) == exp.members for r in rows)
    for eta, fit in res["data"]["fits"].items():
        lin = fit["linear"]
        pts = [r for r in rows if float(r["packing_fraction"]) == float(eta)
               and float(r["force"]) <= lin["f_max"]]
        f, v, s = (np.array([float(r[k]) for r in pts]) for k in ("force", "velocity",
                                                                    "velocity_sem_model"))
        assert len(f) == lin["n"]
        w = f**2 / s**2
        assert lin["mobility"]["mean"] == pytest.approx(np.sum(f * v / s**2) / np.sum(w),
                                                        rel=1e-9)
        mem = [r for r in members if float(r["packing_fraction"]) == float(eta)
               and float(r["force"]) <= lin["f_max"]]
        slopes = []
        for k in sorted({r["member"] for r in mem}):
            fk, vk, sk = (np.array([float(r[c]) for r in mem if r["member"] == k])
                          for c in ("force", "velocity", "velocity_sem_model"))
            slopes.append(np.sum(fk * vk / sk**2) / np.sum(fk**2 / sk**2))
        assert len(slopes) == exp.members
        assert lin["mobility"]["sem"] == pytest.approx(
            np.std(slopes, ddof=1) / np.sqrt(len(slopes)), rel=1e-9)


def test_fig3_quick_again_reads_the_finished_members(fig3):
    """Running the same figure again recomputes nothing: every member's run.h5 is untouched
    and the numbers are the same."""
    out, res = fig3
    files = sorted((out / "quick" / "fig3" / "campaign").glob("members/*/run.h5"))
    assert len(files) == experiment("fig3", "quick").runs
    before = [(p.stat().st_mtime_ns, p.stat().st_ino) for p in files]
    again = make("fig3", "quick", out, workers=1, progress=False)
    assert [(p.stat().st_mtime_ns, p.stat().st_ino) for p in files] == before
    assert again["data"] == res["data"]
    assert json.loads((out / "quick" / "fig3" / "result.json").read_text())["data"] == res["data"]


@pytest.mark.parametrize("figure", ["fig4", "fig5", "fig6"])
def test_drag_figures_quick(tmp_path, figure):
    """Each v(F) figure from its own quick campaign: the CSV holds one row per grid point it
    plots, with the ensemble of the experiment's members."""
    res = make(figure, "quick", tmp_path, workers=2, progress=False)
    exp = experiment(figure, "quick")
    assert (tmp_path / "quick" / figure / f"{figure}.png").stat().st_size > 1000
    rows = _csv(res["csv"][0])
    assert rows, res["csv"]
    assert res["cost"]["runs"] == exp.runs + (figure == "fig4")  # fig4: the inset run
    if figure == "fig4":  # one mobility per (restitution, packing fraction) of the grid
        assert len(rows) == len(exp.grid["dynamics.restitution"]) * len(
            exp.grid["system.packing_fraction"])
    else:
        assert len(rows) == len(exp.points())


def test_front_figures_quick(tmp_path):
    """Fig. 1: the snapshots are at the experiment's times, one CSV row per particle and
    snapshot; Fig. 2: the front speeds under every definition in result.json."""
    r1 = make("fig1", "quick", tmp_path, workers=1, progress=False)
    exp = experiment("fig1", "quick")
    assert r1["data"]["times"] == pytest.approx(list(exp.extra["times"]), abs=1e-9)
    n = exp.base["system"]["n"] + 1  # with the intruder
    rows = _csv(tmp_path / "quick" / "fig1" / "fig1.csv")
    assert len(rows) == n * len(exp.extra["times"])
    r2 = make("fig2", "quick", tmp_path, workers=1, progress=False)
    assert (tmp_path / "quick" / "fig2" / "fig2.png").exists() and r2["data"]


def test_the_exact_force_model_runs_every_run_of_a_figure_in_its_own_tree(tmp_path):
    """`evmd paper fig4 --force-model exact`: fig4's sources (fig3, fig5) and its inset run
    under the exact force, all in DIR/quick-exact (the kicks' tree untouched), result.json
    says so and lists it among the assumptions; a bad --force-model is one line, exit 2."""
    r = CliRunner().invoke(app, ["paper", "fig4", "--out", str(tmp_path), "--force-model",
                                 "exact", "--quiet"])
    assert r.exit_code == 0, r.output
    assert not (tmp_path / "quick").exists()
    res = json.loads((tmp_path / "quick-exact" / "fig4" / "result.json").read_text())
    assert res["force_model"] == "exact" and "force_model = 'exact'" in \
        res["experiment"]["assumptions"][-1]
    members = list(tmp_path.glob("quick-exact/*/*/members/*/member.json"))
    inset = list(tmp_path.glob("quick-exact/fig4/inset/members/*/member.json"))
    assert len(members) >= res["cost"]["runs"] and len(inset) == 1  # fig4 uses F <= 100
    for mj in members:
        assert json.loads(mj.read_text())["config"]["intruder"]["force_model"] == "exact"
    r = CliRunner().invoke(app, ["paper", "fig3", "--out", str(tmp_path / "o"),
                                 "--force-model", "smooth"])
    assert r.exit_code == 2 and "kicks | exact" in r.output and "Traceback" not in r.output
    assert not (tmp_path / "o").exists()


def test_an_analysis_that_fails_is_one_line_and_keeps_the_runs(tmp_path, monkeypatch):
    """A figure whose runs finished but cannot be analysed (e.g. a front that reaches the
    wall before it can be fitted) ends with one line naming the figure, the reason and where
    the runs are, exit status 1, not a traceback; the members stay."""
    from evmd.paper import figures as FG

    def broken(*a, **k):
        raise ValueError("the front reaches the far wall before it can be fitted")

    monkeypatch.setitem(FG.FIGURE_FUNCTIONS, "fig5", broken)
    r = CliRunner().invoke(app, ["paper", "fig5", "--scale", "quick", "--out", str(tmp_path),
                                 "--workers", "1", "--quiet"])
    assert r.exit_code == 1, r.output
    assert "fig5 (quick): the analysis of the finished runs failed" in r.output
    assert "Traceback" not in r.output
    assert len(list((tmp_path / "quick" / "fig5" / "campaign").glob("members/*/run.h5"))) == \
        experiment("fig5", "quick").runs
