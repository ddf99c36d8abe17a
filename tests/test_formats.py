"""Formats other tools read: run.h5 against the H5MD 1.1 specification and its units module
(checked by rules written from the spec and by pyh5md, an independent reader), the GSD
export read back with gsd.hoomd, the LAMMPS dump's steps and times read by MDAnalysis;
and first contact: `evmd config` agrees with `evmd run`, the compile notice, the crosscheck
extra's install hint."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

import evmd
from evmd.cli import app
from evmd.io.h5md import OBSERVABLE_UNITS
from evmd.io.trajectory import Trajectory

ROOT = Path(__file__).resolve().parents[1]
CFG = {"system": {"n": 60, "packing_fraction": 0.35, "boundary": "periodic-x"},
       "dynamics": {"restitution": 0.9, "friction": 1.0},
       "intruder": {"enabled": True, "force": 20.0, "position": [24.0, 13.0]},  # lx = 26.9
       "run": {"duration": 2.0, "sample_interval": 0.05, "seed": 4},
       "output": {"trajectory_interval": 0.25, "checkpoint_interval": 0.5}}
FRAMES = 9  # t = 0, 0.25, ..., 2.0


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("formats") / "run"
    evmd.run(CFG, d)
    return d


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


# ============================================================================ H5MD rules
# Written from the H5MD 1.1 text (h5md.html: "H5MD metadata", "Modules", "Time-dependent
# data", "Particles group", "Simulation box", "Observables group") and the units module
# 1.0 (modules/units.html), not from evmd's writer.

def _is_fixed_ascii_scalar(obj, name) -> bool:
    aid = obj.attrs.get_id(name)
    t = aid.get_type()
    return (isinstance(t, h5py.h5t.TypeStringID) and not t.is_variable_str()
            and t.get_cset() == h5py.h5t.CSET_ASCII and aid.shape == ())


def _is_int_version(obj, name) -> bool:
    v = obj.attrs.get(name)
    return v is not None and np.asarray(v).dtype.kind in "iu" and np.shape(v) == (2,)


UNIT_FACTOR = re.compile(r"^(?P<sym>[A-Za-z_][A-Za-z_]*)(?P<pow>[+-][1-9][0-9]*)?$")
NUMBER = re.compile(r"^[0-9]+(\.[0-9]+)?([+-][0-9]+)?$")


def unit_problems(text: str, symbols: set[str]) -> list[str]:
    """The units module's unit string: factors separated by a space; at most one number,
    first; a symbol with an optional non-zero signed integer power; each symbol once."""
    out, seen = [], set()
    factors = text.split(" ")
    for k, f in enumerate(factors):
        if NUMBER.match(f):
            if k != 0:
                out.append(f"{text!r}: a numeric factor must be the first")
            continue
        m = UNIT_FACTOR.match(f)
        if not m:
            out.append(f"{text!r}: factor {f!r} is not symbol[+-power]")
            continue
        if m["sym"] in seen:
            out.append(f"{text!r}: symbol {m['sym']!r} twice")
        seen.add(m["sym"])
        if m["sym"] not in symbols:
            out.append(f"{text!r}: symbol {m['sym']!r} is not declared by the unit system")
    return out


def _time_element_problems(path, g) -> list[str]:
    """Explicit step and time storage: step Integer[variable] increasing, time
    Float/Integer[variable] increasing, value's first dimension equal to theirs."""
    out = []
    for k in ("step", "value"):
        if k not in g or not isinstance(g[k], h5py.Dataset):
            return [f"{path}: time-dependent element without a {k} dataset"]
    step = g["step"]
    if step.dtype.kind not in "iu":
        out.append(f"{path}/step is not Integer")
    if step.ndim == 1:
        s = step[()]
        if len(s) > 1 and not (np.diff(s) > 0).all():
            out.append(f"{path}/step is not monotonically increasing")
        if g["value"].shape[:1] != step.shape:
            out.append(f"{path}: value's first dimension != len(step)")
        if "time" in g:
            t = g["time"]
            if t.dtype.kind not in "fiu" or t.shape != step.shape:
                out.append(f"{path}/time is not a Float[variable] matching step")
            elif len(t) > 1 and not (np.diff(t[()]) > 0).all():
                out.append(f"{path}/time is not monotonically increasing")
    elif step.ndim != 0:
        out.append(f"{path}/step is neither [variable] nor scalar")
    return out


def h5md_violations(h5) -> list[str]:
    """Every rule above that ``h5`` breaks (empty: the file follows them)."""
    out = []
    if "h5md" not in h5:
        return ["no /h5md group"]
    md = h5["h5md"]
    if not _is_int_version(md, "version") or list(md.attrs["version"]) != [1, 1]:
        out.append("/h5md version is not Integer[2] = [1, 1]")
    for grp, names in (("author", ("name",)), ("creator", ("name", "version"))):
        if grp not in md:
            out.append(f"/h5md/{grp} missing")
            continue
        for n in names:
            if n not in md[grp].attrs or not _is_fixed_ascii_scalar(md[grp], n):
                out.append(f"/h5md/{grp} {n} is not a fixed-length string[]")
    symbols = set()
    for name, mod in md.get("modules", {}).items():
        if not _is_int_version(mod, "version"):
            out.append(f"/h5md/modules/{name} has no Integer[2] version")
    units = md.get("modules/units")
    if units is None:
        out.append("no units module in /h5md/modules")
    else:
        if list(units.attrs.get("version", [])) != [1, 0]:
            out.append("units module version is not [1, 0]")
        if "system" not in units.attrs or not _is_fixed_ascii_scalar(units, "system"):
            out.append("units module: system is not a fixed-length string[]")
        # evmd declares its symbols as "sym: meaning; sym: meaning" (the module allows
        # further module-specific information)
        text = units.attrs.get("symbols", b"").decode()
        symbols = {part.split(":")[0].strip() for part in text.split(";") if ":" in part}

    def visit(name, obj):
        if "unit" in obj.attrs:
            if not _is_fixed_ascii_scalar(obj, "unit"):
                out.append(f"/{name} unit is not a fixed-length ASCII string[]")
            else:
                out.extend(f"/{name}: {p}" for p in
                           unit_problems(obj.attrs["unit"].decode(), symbols))
    h5.visititems(visit)

    for gname, part in h5.get("particles", {}).items():
        path = f"/particles/{gname}"
        if "box" not in part:
            out.append(f"{path} has no box")
            continue
        box = part["box"]
        dim = box.attrs.get("dimension")
        if dim is None or np.asarray(dim).shape != () or np.asarray(dim).dtype.kind not in "iu":
            out.append(f"{path}/box dimension is not Integer[]")
            continue
        aid = box.attrs.get_id("boundary")
        t = aid.get_type()
        if not isinstance(t, h5py.h5t.TypeStringID) or t.is_variable_str() or aid.shape != (dim,):
            out.append(f"{path}/box boundary is not a fixed-length String[D]")
        if any(b.decode() not in ("periodic", "none") for b in box.attrs["boundary"]):
            out.append(f"{path}/box boundary holds values other than periodic/none")
        if "edges" in box and box["edges"].shape != (dim,):
            out.append(f"{path}/box edges is not a D-vector")
        for el in ("position", "velocity", "image"):
            if el in part:
                out.extend(_time_element_problems(f"{path}/{el}", part[el]))
                if part[el]["value"].shape[2:] != (dim,):
                    out.append(f"{path}/{el} value is not [variable][N][D]")
        if "image" in part and "position" not in part:
            out.append(f"{path}: image without position")
        if "image" in part:  # image's step and time must be hard links of position's
            for k in ("step", "time"):
                if k in part["position"] and part["image"][k] != part["position"][k]:
                    out.append(f"{path}/image/{k} is not position's (hard link)")
        for el in ("species", "mass", "id"):
            if el in part and isinstance(part[el], h5py.Dataset) and part[el].ndim != 1:
                out.append(f"{path}/{el}: a time-independent element of shape [N]")
    for name, obj in h5.get("observables", {}).items():
        if isinstance(obj, h5py.Group):
            out.extend(_time_element_problems(f"/observables/{name}", obj))
    return out


def test_run_file_follows_h5md(run_dir):
    with h5py.File(run_dir / "run.h5", "r") as h5:
        assert h5md_violations(h5) == []


def test_every_element_with_a_dimension_has_a_unit(run_dir):
    """evmd's part of the units module: time, positions, velocities, box, mass, radius and
    every observable with a dimension carry a unit; counts and ratios do not."""
    with h5py.File(run_dir / "run.h5", "r") as h5:
        p = h5["particles/all"]
        units = {k: p[k].attrs["unit"].decode() for k in
                 ("position/value", "velocity/value", "position/time", "box/edges", "mass",
                  "radius")}
        assert units == {"position/value": "R_s", "velocity/value": "R_s time-1",
                         "position/time": "time", "box/edges": "R_s", "mass": "m_s",
                         "radius": "R_s"}
        assert "unit" not in p["image/value"].attrs
        obs = h5["observables"]
        assert obs["temperature/value"].attrs["unit"] == b"m_s R_s+2 time-2"
        assert obs["intruder_vx/value"].attrs["unit"] == b"R_s time-1"
        assert obs["momentum_x/value"].attrs["unit"] == b"m_s R_s time-1"
        assert obs["temperature/time"].attrs["unit"] == b"time"
        assert "unit" not in obs["collisions/value"].attrs
        assert "unit" not in obs["min_gap/value"].attrs
    # every sampled observable has a decided unit (a new one must be added to the table)
    assert set(evmd.RunData(run_dir).observables) <= set(OBSERVABLE_UNITS)


def _copy(run_dir, tmp_path):
    dst = tmp_path / "copy"
    shutil.copytree(run_dir, dst)
    return dst / "run.h5"


@pytest.mark.parametrize("breakage, expected", [
    ("var_unit", "unit is not a fixed-length ASCII string"),
    ("bad_unit", "is not symbol[+-power]"),
    ("undeclared_symbol", "is not declared"),
    ("step_order", "step is not monotonically increasing"),
    ("no_units_module", "no units module"),
    ("boundary_value", "values other than periodic/none"),
    ("var_creator", "creator name is not a fixed-length string"),
])
def test_rules_catch_violations(run_dir, tmp_path, breakage, expected):
    """The rules above can fail: each breaks on a file changed against the spec."""
    path = _copy(run_dir, tmp_path)
    with h5py.File(path, "r+") as h5:
        if breakage == "var_unit":
            h5["observables/temperature/value"].attrs["unit"] = "m_s R_s+2 time-2"  # vlen str
        elif breakage == "bad_unit":
            h5["observables/temperature/value"].attrs["unit"] = np.bytes_(b"R_s/time")
        elif breakage == "undeclared_symbol":
            h5["observables/temperature/value"].attrs["unit"] = np.bytes_(b"kg m+2 s-2")
        elif breakage == "step_order":
            g = h5["observables/temperature"]
            s = g["step"][()]
            del g["step"]
            g["step"] = s[::-1]
        elif breakage == "no_units_module":
            del h5["h5md/modules/units"]
        elif breakage == "boundary_value":
            h5["particles/all/box"].attrs["boundary"] = np.array([b"periodic", b"wall"])
        elif breakage == "var_creator":
            h5["h5md/creator"].attrs["name"] = "evmd"
    with h5py.File(path, "r") as h5:
        problems = h5md_violations(h5)
    assert any(expected in p for p in problems), problems


def test_observables_are_time_series_with_shared_step_and_time(run_dir):
    """/observables/<name> = {step, time, value}; step = round(t / sample_interval), i.e.
    k for the sample at k * 0.05; step and time are the same datasets in every element; the
    values are RunData's."""
    run = evmd.RunData(run_dir)
    n = len(run.observables["time"])
    assert n == 41  # t = 0, 0.05, ..., 2.0
    with h5py.File(run_dir / "run.h5", "r") as h5:
        obs = h5["observables"]
        assert "time" not in obs  # the sample times are the elements' time datasets
        first = obs["temperature"]
        np.testing.assert_array_equal(first["step"][()], np.arange(n))
        np.testing.assert_allclose(first["time"][()], np.arange(n) * 0.05, rtol=0, atol=1e-12)
        for name, g in obs.items():
            assert set(g) == {"step", "time", "value"}, name
            assert g["step"] == first["step"] and g["time"] == first["time"], name
            assert g["value"].shape == (n,) and g["value"].dtype == np.float64
            np.testing.assert_array_equal(g["value"][()], run.observables[name])
    np.testing.assert_array_equal(run.observables["time"], first_time(run_dir))


def first_time(run_dir):
    with h5py.File(run_dir / "run.h5", "r") as h5:
        return h5["observables/temperature/time"][()]


def test_pyh5md_reads_the_file(run_dir):
    """pyh5md (an H5MD reader written by one of the spec's authors) opens the file and sees
    the observables and trajectory as time-dependent elements, the particle data as fixed."""
    pyh5md = pytest.importorskip("pyh5md")
    run = evmd.RunData(run_dir)
    with pyh5md.File(str(run_dir / "run.h5"), "r") as f:
        obs = f["observables"]
        for name in ("temperature", "intruder_x", "collisions"):
            el = pyh5md.element(obs, name)
            assert el.element_type == "TimeElement"
            np.testing.assert_array_equal(el.value[()], run.observables[name])
            np.testing.assert_array_equal(el.time[()], run.observables["time"])
        part = f["particles/all"]
        pos = pyh5md.element(part, "position")
        assert pos.element_type == "TimeElement" and pos.value.shape == (FRAMES, 61, 2)
        assert pyh5md.element(part, "species").element_type == "FixedElement"
        with h5py.File(run_dir / "run.h5", "r") as h5:
            np.testing.assert_array_equal(pos.value[()],
                                          h5["particles/all/position/value"][()])


def test_run_data_reads_the_old_bare_dataset_layout(run_dir, tmp_path):
    """Files written before the H5MD observables (one bare 1-D dataset per observable, time
    among them) read into the same dict."""
    path = _copy(run_dir, tmp_path)
    new = evmd.RunData(path).observables
    with h5py.File(path, "r+") as h5:
        del h5["observables"]
        g = h5.create_group("observables")
        for k, v in new.items():
            g[k] = v
    old = evmd.RunData(path).observables
    assert old.keys() == new.keys()
    for k in new:
        np.testing.assert_array_equal(old[k], new[k])


# ============================================================================ GSD
def test_gsd_export_read_back_by_gsd(run_dir, tmp_path):
    """Every frame read back with gsd.hoomd: 2D (dimensions 2, Lz = 0, z = 0), box [lx, lz],
    positions relative to the box centre in [-L/2, L/2) and equal to evmd's to float32
    (|error| <= L * 2^-24), images, unwrapped positions, velocities, types, diameter, mass,
    step = round(t / dt) and the float64 time in the log."""
    gsd_hoomd = pytest.importorskip("gsd.hoomd")
    out = tmp_path / "t.gsd"
    res = invoke("export", run_dir, "--to", "gsd", "--out", out)
    assert res.exit_code == 0, res.stderr
    assert f"{FRAMES} frame(s)" in res.stdout and "dt = 0.25" in res.stdout
    with h5py.File(run_dir / "run.h5", "r") as h5, gsd_hoomd.open(str(out), "r") as f:
        tr = Trajectory(h5)
        assert len(f) == len(tr) == FRAMES
        L = tr.edges
        tol = float(L.max()) * 2.0**-23  # float32 rounding of the shift and of the value
        for k, snap in enumerate(f):
            fr = tr.frame(k)
            c = snap.configuration
            assert c.dimensions == 2 and c.step == round(fr["time"] / 0.25) == k
            np.testing.assert_allclose(c.box, [L[0], L[1], 0, 0, 0, 0], rtol=1e-7)
            assert snap.log["evmd/time"][0] == fr["time"]
            p = snap.particles
            assert p.N == tr.n and p.types == ["small", "big", "intruder"]
            np.testing.assert_array_equal(p.typeid, tr.species)
            assert p.position.dtype == np.float32 and (p.position[:, 2] == 0).all()
            half = (L / 2).astype(np.float32)
            assert (p.position[:, 0] >= -half[0]).all() and (p.position[:, 0] < half[0]).all()
            assert (np.abs(p.position[:, 1]) <= half[1]).all()  # inside the walls
            # unwrapped positions agree (the image takes any wrap of a float32 edge case)
            ours = fr["position"] + fr["image"] * L - L / 2
            theirs = p.position[:, :2].astype(np.float64) + p.image[:, :2] * L
            np.testing.assert_allclose(theirs, ours, rtol=0, atol=tol)
            assert (p.image[:, 1] == 0).all() and (p.image[:, 2] == 0).all()
            np.testing.assert_allclose(p.velocity[:, :2], fr["velocity"], rtol=2.0**-23,
                                       atol=1e-30)
            assert (p.velocity[:, 2] == 0).all()
            np.testing.assert_allclose(p.diameter, 2 * tr.radius, rtol=2.0**-23)
            np.testing.assert_allclose(p.mass, tr.mass, rtol=2.0**-23)
        assert f[FRAMES - 1].particles.image[:, 0].max() >= 1  # the intruder wrapped in x


def test_export_options_are_checked(run_dir, tmp_path):
    for args, needle in ((["--to", "gsd", "--time"], "--time are options of --to lammps-dump"),
                         (["--dt", "0"], "--dt = 0.0 is not allowed"),
                         (["--dt", "0.1"], "is not at a multiple of it"),
                         (["--to", "xyz"], "--to = 'xyz' is not allowed")):
        res = invoke("export", run_dir, "--out", tmp_path / "x", *args)
        assert res.exit_code == 2, (args, res.stdout)
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0], (args, res.stderr)
        assert not (tmp_path / "x").exists(), args  # refused before anything is written


# ============================================================================ LAMMPS dump
def _mda(path, **kw):
    mda = pytest.importorskip("MDAnalysis")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # MDAnalysis warns about guessed masses/elements
        return mda.Universe(str(path), format="LAMMPSDUMP", **kw)


def test_lammps_dump_steps_give_mdanalysis_the_times(run_dir, tmp_path):
    """TIMESTEP = round(t / dt): with the dt evmd prints, MDAnalysis's ts.time is the
    simulated time, for the default dt and for a finer one."""
    with h5py.File(run_dir / "run.h5", "r") as h5:
        times = h5["particles/all/position/time"][()]
    for dt in (None, 0.05):
        out = tmp_path / f"t{dt}.lammpstrj"
        res = invoke("export", run_dir, "--out", out, *(["--dt", dt] if dt else []))
        assert res.exit_code == 0, res.stderr
        used = 0.25 if dt is None else dt
        assert f"dt = {used!r}" in res.stdout
        u = _mda(out, dt=used)
        assert len(u.trajectory) == FRAMES
        got = np.array([ts.time for ts in u.trajectory])
        np.testing.assert_allclose(got, times, rtol=1e-12, atol=1e-12)
        steps = [int(ts.data["step"]) for ts in u.trajectory]
        assert steps == [round(t / used) for t in times]


def test_lammps_dump_time_lines(run_dir, tmp_path):
    """--time: an ITEM: TIME block with the exact time before each ITEM: TIMESTEP (the
    layout LAMMPS's dump_modify time yes writes and OVITO reads), parsed here by hand."""
    out = tmp_path / "time.lammpstrj"
    res = invoke("export", run_dir, "--out", out, "--time")
    assert res.exit_code == 0, res.stderr
    lines = out.read_text().splitlines()
    with h5py.File(run_dir / "run.h5", "r") as h5:
        times = h5["particles/all/position/time"][()]
    starts = [k for k, ln in enumerate(lines) if ln == "ITEM: TIME"]
    assert len(starts) == FRAMES
    for k, i in enumerate(starts):
        assert float(lines[i + 1]) == times[k]
        assert lines[i + 2] == "ITEM: TIMESTEP" and int(lines[i + 3]) == k
        assert lines[i + 4] == "ITEM: NUMBER OF ATOMS" and int(lines[i + 5]) == 61


# ============================================================================ first contact
def test_config_without_argument_is_the_main_job():
    """`evmd config` with no argument prints what `evmd run` with no argument runs;
    --example NAME each built-in config; --defaults the library defaults."""
    from evmd.cli import EXAMPLES, MAIN_JOB
    res = invoke("config", "--json")
    assert res.exit_code == 0, res.stderr
    assert json.loads(res.stdout) == evmd.load_config(EXAMPLES / f"{MAIN_JOB}.toml").to_dict()
    assert json.loads(res.stdout) != evmd.Config().to_dict()  # so the test can tell them apart
    res = invoke("config", "--json", "--defaults")
    assert json.loads(res.stdout) == evmd.Config().to_dict()
    for path in EXAMPLES.glob("*.toml"):
        res = invoke("config", "--json", "--example", path.stem)
        assert json.loads(res.stdout) == evmd.load_config(path).to_dict(), path.stem
    res = invoke("config", "--example", "nope")
    assert res.exit_code == 2 and "allowed: equilibrium, front, intruder" in res.stderr


def test_help_lists_the_examples():
    names = sorted(p.stem for p in (ROOT / "evmd" / "examples").glob("*.toml"))
    for cmd in ("run", "config"):
        text = " ".join(invoke(cmd, "--help").stdout.split())
        assert ", ".join(names) in text, cmd


def test_compile_notice(run_dir, monkeypatch, tmp_path):
    """The kernels a run compiles are warm after a run (this process); a kernel never
    compiled is cold; `evmd run` says so once unless quiet."""
    from evmd.kernels import _jit

    assert _jit.cache_is_warm()

    @_jit.kernel
    def never_called(a):
        return a

    assert not _jit.cache_is_warm([never_called])
    monkeypatch.setattr(_jit, "cache_is_warm", lambda *a: False)
    cfg = tmp_path / "c.toml"
    cfg.write_text("[system]\nn = 30\npacking_fraction = 0.3\n[run]\nduration = 0.1\n"
                   "sample_interval = 0.05\n")
    res = invoke("run", cfg, "--out", tmp_path / "r", "--no-summary")
    assert res.exit_code == 0, res.stderr
    assert res.stderr.count(_jit.COMPILE_NOTICE) == 1
    res = invoke("run", cfg, "--out", tmp_path / "q", "--no-summary", "-q")
    assert _jit.COMPILE_NOTICE not in res.stderr
    monkeypatch.setattr(_jit, "cache_is_warm", lambda *a: True)
    res = invoke("run", cfg, "--out", tmp_path / "w", "--no-summary")
    assert res.exit_code == 0 and _jit.COMPILE_NOTICE not in res.stderr


def test_crosscheck_says_how_to_install_it(tmp_path):
    """Without LAMMPS and MDAnalysis (the crosscheck extra) `crosscheck` ends with one line
    naming the install command, exit status 2."""
    code = ("import sys\n"
            "sys.modules['lammps'] = None\nsys.modules['MDAnalysis'] = None\n"
            "from crosscheck.cli import main\nmain(sys.argv[1:])\n")
    for args in (["info"], ["run", "temperature", "--out", str(tmp_path / "x")]):
        out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True,
                             text=True, cwd=ROOT, check=False)
        assert out.returncode == 2, (args, out.stdout, out.stderr)
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and "pip install 'evmd[crosscheck]'" in lines[0], out.stderr
        assert "lammps and MDAnalysis" in lines[0]
