"""Run configuration: TOML file or dict with the same keys, validated before anything runs.

Every parameter is documented with its unit in brackets. Simulation units: R_s = 1 (small-disk
radius), m_s = 1 (small-disk mass), k_B T = 1 at the reference temperature (k_B = 1).

Errors are ``ConfigError`` naming the parameter, the value and the allowed range; unknown keys
get a did-you-mean suggestion.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import json
import math
import numbers
import tomllib
import warnings
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np


class ConfigError(ValueError):
    """A configuration value is missing, unknown or out of its allowed range."""


BOUNDARIES = ("periodic", "periodic-x", "walls")
DRIVING_KINDS = ("auto", "single", "pair", "none")
COLLAPSE_GUARDS = ("tc", "velocity", "both", "none")
CONTACT_MODELS = ("jenkins-mancini", "luding")
AMPLITUDE_MODELS = ("enskog", "measured")
INTRUDER_POSITIONS = ("center", "left")
FORCE_MODELS = ("exact", "kicks")
PRESSED_CONTACTS = ("impulses", "bounce")
PACKING_PROTOCOLS = ("lubachevsky-stillinger",)
EQUILIBRATION_DYNAMICS = ("elastic", "run")


@dataclass
class System:
    """[system] the box and the fluid."""

    n: int = 1000
    """number of fluid disks (the intruder is extra)"""
    packing_fraction: float = 0.3
    """area fraction of all disks including the intruder, in (0, 0.9069)"""
    aspect_ratio: float = 1.0
    """Lx/Lz"""
    boundary: str = "periodic"
    """"periodic" | "periodic-x" (walls at z = 0 and Lz) | "walls" (walls everywhere)"""
    small_fraction: float = 0.5
    """number fraction of small disks"""
    small_radius: float = 1.0
    """[R_s] radius of the small disks"""
    big_radius: float = 1.25
    """[R_s] radius of the big disks (paper: R_s:R_b = 4:5)"""
    small_mass: float = 1.0
    """[m_s]"""
    big_mass: float = 1.5625
    """[m_s] (paper: m_s:m_b = 16:25)"""
    initial: str = ""
    """path of a prepared start state (HDF5 from `evmd prepare`), relative to the TOML file's
    folder (a dict: to the working directory); empty: build one"""
    member: int = 0
    """ensemble member to take from ``initial``"""
    cell_size: float = 0.0
    """[R_s] minimal cell width; 0: the largest fluid contact distance"""


@dataclass
class Dynamics:
    """[dynamics] collisions and friction."""

    restitution: float = 1.0
    """normal restitution eps of disk-disk collisions (Eq. 1), in (0, 1]"""
    friction: float = 0.0
    """[1/time] viscous friction gamma (force -gamma m v), >= 0"""
    wall_restitution: float = 1.0
    """normal restitution of the hard walls, in (0, 1]"""
    collapse_guard: str = "tc"
    """inelastic-collapse guard: "tc" | "velocity" | "both" | "none" (only acts if eps < 1)"""
    tc_time: float = 1e-5
    """[time] TC model: a collision is elastic if either disk collided less than this ago"""
    guard_velocity: float = 1e-6
    """[R_s/time] "velocity" guard: elastic below this relative normal speed"""


@dataclass
class Driving:
    """[driving] the stochastic kicks (Eqs. 2, 6, 7)."""

    kind: str = "auto"
    """"auto" (single kicks if friction > 0, pair kicks if 0, none if nothing dissipates) |
    "single" | "pair" | "none" """
    temperature: float = 1.0
    """[m_s R_s^2/time^2] target granular temperature of Eq. 7, and of the initial velocities"""
    frequency: Any = "enskog"
    """[1/time] f_dr: "enskog" (f_dr = omega_E) or a number"""
    kick_intruder: bool = True
    """the intruder takes part in the kicks (Eq. 4 kicks every particle)"""
    kick_range: float = 1.0
    """[R_s] pair kicks: partners have a gap r - sigma below this"""
    contact_model: str = "jenkins-mancini"
    """contact values for omega_E: "jenkins-mancini" | "luding" """
    amplitude: Any = "enskog"
    """[m_s R_s/time] p_dr: "enskog" (Eq. 7 with omega_E of the contact model: the paper) |
    "measured" (from the stationary energy balance measured in a calibration run from the
    start state, iterated; evmd.model.calibration) | a number > 0"""
    calibration_time: float = 20.0
    """[time] length of one calibration round (amplitude = "measured"); its second half is
    measured"""
    calibration_rounds: int = 3
    """calibration rounds (amplitude = "measured"), each continuing the one before with the
    p_dr it gave"""


@dataclass
class Intruder:
    """[intruder] the pulled tracer (Eq. 3)."""

    enabled: bool = False
    """add one intruder (species 2) to the fluid"""
    radius: float = 2.0
    """[R_s]"""
    mass: float = 4.0
    """[m_s]"""
    force: float = 0.0
    """[m_s R_s/time^2] constant pulling force F along +x"""
    force_model: str = "exact"
    """how the force acts: "exact" (integrated exactly between events, no kicks) | "kicks"
    (the paper's kicks F Delta t every kick_interval, Eq. 3)"""
    kick_interval: Any = "auto"
    """[time] Delta t of the kicks F Delta t: "auto" (1e-4/omega_E) or a number; with
    force_model = "kicks" every Delta t, with "exact" only in pressed contacts"""
    pressed_contacts: str = "impulses"
    """force_model = "exact", a contact the force presses (after a collision the pair would
    meet again within kick_interval): "impulses" (the intruder takes the force as kicks
    F Delta t, midpoint rule, its impulse F t still exact, until it flies a kick interval
    without a collision; docs/driving.md) | "bounce" (the force acts continuously there too:
    the contact chatters at the collapse guard's time scale)"""
    position: Any = "center"
    """"center" | "left" (near the left end, for the momentum front) | [x, z] in [R_s]"""
    force_off_equilibration: float = 0.0
    """[time] before the force is switched on, the start state (any: placement, lattice,
    compression, file) runs this long under the configured dynamics and driving with the
    force off (the paper's Sec. 3.2: configurations are equilibrated, then the force is
    switched on); t = 0 of the run is the switch-on; 0: the force is on from the start"""


@dataclass
class Run:
    """[run] duration, sampling and randomness."""

    duration: float = 10.0
    """[time] simulated time after equilibration"""
    equilibration: float = 0.0
    """[time] simulated before the sampled part; excluded from averages"""
    sample_interval: float = 0.1
    """[time] between samples of the observables"""
    seed: int = 0
    """root seed; the run is a pure function of (config, seed)"""
    watchdog_factor: float = 1000.0
    """stop if events per unit time exceed this multiple of the Enskog estimate"""
    neighbour_search: str = "auto"
    """how the engine finds the disks a disk can hit: "cells" (cell lists and cell-crossing
    events), "lists" (neighbour lists with a shell, rebuilt when a disk leaves its shell;
    not with pair kicks or intruder.force_model = "exact"), "auto" (lists at packing
    fraction >= 0.6 where they apply, >= 0.75 with the intruder's force kicks; else cells:
    the faster of the two, docs/performance.md). The same physics either way; trajectories
    differ in round-off"""
    neighbour_shell: Any = "auto"
    """[R_s] the lists' shell: a disk's list holds every disk within R_i + R_j + shell of
    it, and is rebuilt when the disk has moved shell/2; "auto": 1.2 at packing fraction 0.8
    rising to 2.0 at 0.6 (made 10% smaller whenever a list overflows)"""


@dataclass
class Output:
    """[output] what is written besides the observables."""

    trajectory_interval: float = 0.0
    """[time] between trajectory frames; 0: none"""
    checkpoint_interval: float = 0.0
    """[time] simulated time between checkpoints (taken at the first sample at or after each
    multiple); 0: none by simulated time (still at the start and the end)"""
    checkpoint_wall_seconds: float = 600.0
    """[s] wall time between checkpoints (taken at the first sample after it); 0: none"""


@dataclass
class Packing:
    """[packing] dense start states by compression (evmd.init.packing, `evmd prepare`)."""

    protocol: str = "lubachevsky-stillinger"
    """compression protocol: "lubachevsky-stillinger" (event-driven growth of all radii)"""
    growth_rate: float = 0.002
    """[1/time] d lambda/dt, the rate at which every radius R_i lambda grows towards its final
    value (lambda -> 1), in units where the compression runs at T = 1 and m_s = 1"""
    start_fraction: float = 0.35
    """packing fraction of the random placement the growth starts from, in (0, 0.45]"""
    rescale_tolerance: float = 0.2
    """velocities are rescaled to T = 1 whenever the kinetic energy has grown by this
    fraction, in (0, 10]"""
    max_pressure: float = 1e4
    """reduced pressure Z = PA/(NT) at which the growth counts as jammed (stops with an
    error naming the reachable packing fraction), > 2"""
    max_events: int = 0
    """event budget of one compression; 0: 20000 per disk"""
    equilibration: float = 2.0
    """[time] run after the compression under the production engine; 0: none"""
    equilibration_dynamics: str = "elastic"
    """"elastic" (eps = 1, no friction, no driving) | "run" (the configured dynamics and
    driving; the intruder force is off in both)"""


SECTIONS = {
    "system": System,
    "dynamics": Dynamics,
    "driving": Driving,
    "intruder": Intruder,
    "run": Run,
    "output": Output,
    "packing": Packing,
}


@dataclass
class Config:
    """The whole configuration. Build with ``Config.from_dict`` or ``load_config``."""

    system: System = field(default_factory=System)
    dynamics: Dynamics = field(default_factory=Dynamics)
    driving: Driving = field(default_factory=Driving)
    intruder: Intruder = field(default_factory=Intruder)
    run: Run = field(default_factory=Run)
    output: Output = field(default_factory=Output)
    packing: Packing = field(default_factory=Packing)

    @classmethod
    def from_dict(cls, data: dict | None = None, stored: bool = False) -> "Config":
        """Validate a nested dict (TOML layout) and fill defaults. ``stored``: a config read
        back from a run file (no warnings about it)."""
        data = {} if data is None else copy.deepcopy(data)
        if not isinstance(data, dict):
            raise ConfigError(f"config must be a table of sections, got {type(data).__name__}")
        kwargs = {}
        for name, value in data.items():
            if name not in SECTIONS:
                raise ConfigError(f"unknown config section [{name}]{_suggest(name, SECTIONS)}; "
                                  f"allowed: {', '.join(SECTIONS)}")
            if not isinstance(value, dict):
                raise ConfigError(f"[{name}] must be a table, got {short(value)}")
            kwargs[name] = _build_section(name, SECTIONS[name], value)
        cfg = cls(**kwargs)
        validate(cfg, plan=not stored)
        return cfg

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    def replace(self, **sections) -> "Config":
        """A copy with some keys changed: ``cfg.replace(run={"duration": 5})``."""
        d = self.to_dict()
        for sec, vals in sections.items():
            if sec not in SECTIONS:
                raise ConfigError(f"unknown config section [{sec}]{_suggest(sec, SECTIONS)}")
            d[sec].update(vals)
        return Config.from_dict(d)


def load_config(path: str | Path) -> Config:
    """Read and validate a TOML config file. A relative ``[system] initial`` path is taken
    relative to the config file's folder (where the file was written next to it), and stored
    absolute."""
    if isinstance(path, (Config, dict)):
        return as_config(path)
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"config file {path} does not exist") from None
    except IsADirectoryError:
        raise ConfigError(f"config file {path} is a directory") from None
    except OSError as exc:
        raise ConfigError(f"config file {clip(path, 120)} cannot be read ({exc.strerror})") from None
    if raw.startswith(b"\xef\xbb\xbf"):  # a UTF-8 byte-order mark (some Windows editors)
        raw = raw[3:]
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise ConfigError(f"config file {path} is not UTF-8 text: byte 0x{raw[exc.start]:02x} "
                          f"on line {line}; allowed: a UTF-8 TOML file (save it as UTF-8)") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file {path} is not valid TOML: {exc}") from None
    if not data:
        warnings.warn(f"config file {path} sets nothing: the library defaults are used (`evmd "
                      f"config` prints them)", UserWarning, stacklevel=1)
    system = data.get("system")
    if isinstance(system, dict) and isinstance(system.get("initial"), str) and system["initial"]:
        initial = Path(system["initial"]).expanduser()
        if not initial.is_absolute():
            system["initial"] = str((path.parent / initial).resolve())
    return Config.from_dict(data)


def as_config(cfg: Config | dict | str | Path | None) -> Config:
    if cfg is None:
        return Config()
    if isinstance(cfg, Config):  # rebuilt, so that values set on it are coerced and checked
        return Config.from_dict(cfg.to_dict())
    if isinstance(cfg, dict):
        return Config.from_dict(cfg)
    return load_config(cfg)


def field_docs() -> dict[str, str]:
    """{"section.key": docstring} of every config key, read from this module's source (the
    string under each field: its unit in brackets, meaning and allowed range)."""
    import ast
    import inspect
    import sys

    tree = ast.parse(inspect.getsource(sys.modules[__name__]))
    section_of = {cls.__name__: name for name, cls in SECTIONS.items()}
    docs = {}
    for node in tree.body:
        if isinstance(node, ast.ClassDef) and node.name in section_of:
            body = node.body
            for a, b in zip(body, body[1:]):
                if (isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name)
                        and isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant)
                        and isinstance(b.value.value, str)):
                    docs[f"{section_of[node.name]}.{a.target.id}"] = " ".join(b.value.value.split())
    return docs


def to_toml(cfg: Config, comments: bool = True) -> str:
    """The config as TOML (``load_config`` reads it back to the same Config), each key with its
    docstring as a comment."""
    docs = field_docs() if comments else {}

    def string(v):  # a TOML basic string: escape what the spec requires, nothing else
        out = []
        for ch in v:
            if ch in '"\\':
                out.append("\\" + ch)
            elif (ord(ch) < 0x20 and ch != "\t") or ord(ch) == 0x7F:
                out.append(f"\\u{ord(ch):04x}")
            else:
                out.append(ch)
        return '"' + "".join(out) + '"'

    def value(v):
        if _is_bool(v):
            return "true" if v else "false"
        if isinstance(v, str):
            return string(v)
        if isinstance(v, numbers.Integral):
            return str(int(v))
        if isinstance(v, numbers.Real):
            v = float(v)
            return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else
                                                     ("inf" if v > 0 else "-inf"))
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        raise ConfigError(f"cannot write {v!r} as TOML")

    lines = []
    for sec, keys in cfg.to_dict().items():
        lines.append(f"[{sec}]")
        for key, v in keys.items():
            doc = docs.get(f"{sec}.{key}")
            lines.append(f"{key} = {value(v)}" + (f"  # {doc}" if doc else ""))
        lines.append("")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- helpers
def _suggest(name, options):
    close = difflib.get_close_matches(name, list(options), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _build_section(sec_name, cls, values):
    known = {f.name: f for f in fields(cls)}
    out = {}
    for key, val in values.items():
        if key not in known:
            raise ConfigError(f"unknown key {key!r} in [{sec_name}]{_suggest(key, known)}; "
                              f"allowed: {', '.join(known)}")
        default = known[key].default
        out[key] = _coerce(f"{sec_name}.{key}", val, default)
    return cls(**out)


def _is_bool(val):
    return isinstance(val, (bool, np.bool_))


def _coerce(name, val, default):
    """Type check and normalise one value; numpy scalars (grids from np.linspace) become the
    Python numbers they stand for."""
    if isinstance(val, np.ndarray):
        val = val.tolist()
    if isinstance(default, bool):
        if not _is_bool(val):
            raise ConfigError(f"{name} must be true or false, got {short(val)}")
        return bool(val)
    if isinstance(default, int):
        if _is_bool(val) or not isinstance(val, numbers.Real):
            raise ConfigError(f"{name} must be an integer, got {short(val)}")
        if isinstance(val, numbers.Integral):
            return int(val)
        if float(val).is_integer():
            return int(val)
        raise ConfigError(f"{name} must be an integer, got {short(val)}")
    if isinstance(default, float):
        if _is_bool(val) or not isinstance(val, numbers.Real):
            raise ConfigError(f"{name} must be a number, got {short(val)}")
        return float(val)
    if isinstance(default, str) and not isinstance(val, str) and name not in (
            "driving.frequency", "driving.amplitude", "intruder.kick_interval",
            "intruder.position", "run.neighbour_shell"):
        raise ConfigError(f"{name} must be a string, got {short(val)}")
    if isinstance(val, numbers.Real) and not _is_bool(val):
        return float(val)
    if isinstance(val, (list, tuple)):
        return [float(v) if isinstance(v, numbers.Real) and not _is_bool(v) else v for v in val]
    return val


NEIGHBOUR_SEARCHES = ("auto", "cells", "lists")
SEED_LIMIT = 2**63  # seeds are stored as HDF5 int64 attributes


def clip(text: str, limit: int = 400) -> str:
    """``text`` cut in the middle to at most about ``limit`` characters: error messages stay one
    readable line when a value is huge (a 2-million-element array)."""
    text = str(text)
    if len(text) <= limit:
        return text
    half = limit // 2
    return f"{text[:half]} ... [{len(text) - 2 * half} characters cut] ... {text[-half:]}"


def short(value, limit: int = 80) -> str:
    """repr of a value for a message, cut to about ``limit`` characters (lists and arrays: the
    start, the end and their length)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    text = repr(value)
    if len(text) <= limit:
        return text
    n = f" (length {len(value)})" if isinstance(value, (list, tuple, str, dict)) else ""
    return clip(text, limit) + n


def _check(name, value, ok, allowed):
    if not ok:
        raise ConfigError(f"{name} = {short(value)} is not allowed; allowed: {allowed}")


def _finite(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def validate(cfg: Config, plan: bool = True) -> None:
    """Check every value against its allowed range; raise ConfigError on the first failure.
    ``plan``: a config for a run about to be made, not one read back from a file: warn of a
    force on a disabled intruder."""
    s, d, dr, it, r, o = cfg.system, cfg.dynamics, cfg.driving, cfg.intruder, cfg.run, cfg.output
    _check("system.n", s.n, isinstance(s.n, int) and s.n >= 2, "an integer >= 2")
    _check("system.packing_fraction", s.packing_fraction,
           _finite(s.packing_fraction) and 0.0 < s.packing_fraction < 0.9069,
           "0 < packing_fraction < 0.9069 (hexagonal close packing)")
    _check("system.aspect_ratio", s.aspect_ratio, _finite(s.aspect_ratio) and s.aspect_ratio > 0,
           "a finite number > 0 (Lx/Lz)")
    _check("system.boundary", s.boundary, s.boundary in BOUNDARIES, " | ".join(BOUNDARIES))
    _check("system.small_fraction", s.small_fraction,
           _finite(s.small_fraction) and 0.0 <= s.small_fraction <= 1.0, "0 <= small_fraction <= 1")
    for key in ("small_radius", "big_radius", "small_mass", "big_mass"):
        v = getattr(s, key)
        _check(f"system.{key}", v, _finite(v) and v > 0, "a finite number > 0")
    _check("system.member", s.member, s.member >= 0, "an integer >= 0")
    _check("system.cell_size", s.cell_size, _finite(s.cell_size) and s.cell_size >= 0,
           "a finite number >= 0 (0: automatic)")
    _check("dynamics.restitution", d.restitution,
           _finite(d.restitution) and 0.0 < d.restitution <= 1.0, "0 < restitution <= 1")
    _check("dynamics.friction", d.friction, _finite(d.friction) and d.friction >= 0.0,
           "a finite number >= 0 [1/time]")
    _check("dynamics.wall_restitution", d.wall_restitution,
           _finite(d.wall_restitution) and 0.0 < d.wall_restitution <= 1.0,
           "0 < wall_restitution <= 1")
    _check("dynamics.collapse_guard", d.collapse_guard, d.collapse_guard in COLLAPSE_GUARDS,
           " | ".join(COLLAPSE_GUARDS))
    _check("dynamics.tc_time", d.tc_time, _finite(d.tc_time) and d.tc_time >= 0,
           "a finite number >= 0 [time]")
    _check("dynamics.guard_velocity", d.guard_velocity,
           _finite(d.guard_velocity) and d.guard_velocity >= 0, "a finite number >= 0")
    _check("driving.kind", dr.kind, dr.kind in DRIVING_KINDS, " | ".join(DRIVING_KINDS))
    _check("driving.temperature", dr.temperature, _finite(dr.temperature) and dr.temperature > 0,
           "a finite number > 0")
    _check("driving.frequency", dr.frequency,
           dr.frequency == "enskog" or (_finite(dr.frequency) and dr.frequency > 0),
           '"enskog" or a finite number > 0 [1/time]')
    _check("driving.kick_range", dr.kick_range, _finite(dr.kick_range) and dr.kick_range > 0,
           "a finite number > 0 [R_s]")
    _check("driving.contact_model", dr.contact_model, dr.contact_model in CONTACT_MODELS,
           " | ".join(CONTACT_MODELS))
    _check("driving.amplitude", dr.amplitude,
           dr.amplitude in AMPLITUDE_MODELS or (_finite(dr.amplitude) and dr.amplitude > 0),
           '"enskog" | "measured" | a finite number > 0 [m_s R_s/time]')
    _check("driving.calibration_time", dr.calibration_time,
           _finite(dr.calibration_time) and dr.calibration_time > 0, "a finite number > 0 [time]")
    _check("driving.calibration_rounds", dr.calibration_rounds,
           isinstance(dr.calibration_rounds, int) and dr.calibration_rounds >= 1,
           "an integer >= 1")
    _check("intruder.radius", it.radius, _finite(it.radius) and it.radius > 0, "a finite number > 0")
    _check("intruder.mass", it.mass, _finite(it.mass) and it.mass > 0, "a finite number > 0")
    _check("intruder.force", it.force, _finite(it.force), "a finite number")
    _check("intruder.force_model", it.force_model, it.force_model in FORCE_MODELS,
           " | ".join(FORCE_MODELS))
    _check("intruder.pressed_contacts", it.pressed_contacts,
           it.pressed_contacts in PRESSED_CONTACTS, " | ".join(PRESSED_CONTACTS))
    _check("intruder.kick_interval", it.kick_interval,
           it.kick_interval == "auto" or (_finite(it.kick_interval) and it.kick_interval > 0),
           '"auto" or a finite number > 0 [time]')
    _check("intruder.force_off_equilibration", it.force_off_equilibration,
           _finite(it.force_off_equilibration) and it.force_off_equilibration >= 0,
           "a finite number >= 0 [time]")
    pos = it.position
    ok = pos in INTRUDER_POSITIONS or (isinstance(pos, (list, tuple)) and len(pos) == 2
                                       and all(_finite(v) for v in pos))
    _check("intruder.position", pos, ok, '"center" | "left" | [x, z]')
    _check("run.duration", r.duration, _finite(r.duration) and r.duration >= 0, "a finite number >= 0")
    _check("run.equilibration", r.equilibration, _finite(r.equilibration) and r.equilibration >= 0,
           "a finite number >= 0")
    _check("run.sample_interval", r.sample_interval,
           _finite(r.sample_interval) and r.sample_interval > 0, "a finite number > 0")
    _check("run.seed", r.seed, isinstance(r.seed, int) and 0 <= r.seed < SEED_LIMIT,
           "an integer 0 <= seed < 2**63 (stored as a 64-bit integer)")
    _check("run.watchdog_factor", r.watchdog_factor,
           _finite(r.watchdog_factor) and r.watchdog_factor > 1, "a finite number > 1")
    _check("run.neighbour_search", r.neighbour_search, r.neighbour_search in NEIGHBOUR_SEARCHES,
           " | ".join(NEIGHBOUR_SEARCHES))
    sh = r.neighbour_shell
    _check("run.neighbour_shell", sh,
           sh == "auto" or (_finite(sh) and 0.0 < sh <= 10.0),
           '"auto" or a number in (0, 10] [R_s]')
    for key in ("trajectory_interval", "checkpoint_interval", "checkpoint_wall_seconds"):
        v = getattr(o, key)
        _check(f"output.{key}", v, _finite(v) and v >= 0, "a finite number >= 0")
    _validate_packing(cfg.packing)
    if plan and it.force != 0.0 and not it.enabled:
        # stacklevel 1: one location, so Python's default filter shows it once per process
        warnings.warn(f"intruder.force = {it.force!r} has no effect: intruder.enabled = false",
                      UserWarning, stacklevel=1)


def check_run_plan(cfg: Config) -> None:
    """Checks for a run made of run.equilibration + run.duration sampled every
    run.sample_interval (`evmd run`, ensemble members), not for configs read back from files:
    the sampled part must hold a sample."""
    r = cfg.run
    if 0 < r.duration < r.sample_interval:
        raise ConfigError(
            f"run.sample_interval = {r.sample_interval!r} is longer than run.duration = "
            f"{r.duration!r}: the sampled part would hold no sample; allowed: "
            f"0 < sample_interval <= duration")


def _validate_packing(p: Packing) -> None:
    _check("packing.protocol", p.protocol, p.protocol in PACKING_PROTOCOLS,
           " | ".join(PACKING_PROTOCOLS))
    _check("packing.growth_rate", p.growth_rate,
           _finite(p.growth_rate) and 0.0 < p.growth_rate <= 10.0, "0 < growth_rate <= 10 [1/time]")
    _check("packing.start_fraction", p.start_fraction,
           _finite(p.start_fraction) and 0.0 < p.start_fraction <= 0.45,
           "0 < start_fraction <= 0.45 (random placement)")
    _check("packing.rescale_tolerance", p.rescale_tolerance,
           _finite(p.rescale_tolerance) and 0.0 < p.rescale_tolerance <= 10.0,
           "0 < rescale_tolerance <= 10")
    _check("packing.max_pressure", p.max_pressure,
           _finite(p.max_pressure) and p.max_pressure > 2.0, "a finite number > 2")
    _check("packing.max_events", p.max_events, p.max_events >= 0, "an integer >= 0 (0: automatic)")
    _check("packing.equilibration", p.equilibration,
           _finite(p.equilibration) and p.equilibration >= 0, "a finite number >= 0 [time]")
    _check("packing.equilibration_dynamics", p.equilibration_dynamics,
           p.equilibration_dynamics in EQUILIBRATION_DYNAMICS, " | ".join(EQUILIBRATION_DYNAMICS))
