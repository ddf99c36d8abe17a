"""The H5MD parts of run.h5 (H5MD 1.1, https://www.nongnu.org/h5md/h5md.html, with its units
module 1.0, https://www.nongnu.org/h5md/modules/units.html): the ``/h5md`` metadata and the
``/observables`` elements. The trajectory (``/particles/all``) is evmd.io.trajectory.

    /h5md                      attrs version = [1, 1]
         author/               attrs name (fixed-length string)
         creator/              attrs name = "evmd", version (fixed-length strings)
         modules/units/        attrs version = [1, 0], system = "evmd-reduced", symbols
    /observables/<name>/       one time-dependent element per sampled observable:
         step                  int64 (S,): k for the sample at time k * run.sample_interval
                               (round(t / sample_interval); the run's start time is a multiple
                               of it only if the start state's time is)
         time                  float64 (S,) [time], attr unit = "time"
         value                 float64 (S,), attr unit (absent for dimensionless values)

``step`` and ``time`` are one pair of datasets hard-linked into every observable (they are
sampled together; H5MD allows the sharing). The sample times themselves are the ``time``
datasets: there is no ``/observables/time`` element.

Units (the units module): one attribute ``unit`` on every dataset with a dimension, a
fixed-length ASCII string of unit factors separated by spaces, each a symbol with an optional
signed power ("R_s", "R_s time-1", "m_s R_s+2 time-2"). The symbols are the reduced units of
the paper: ``R_s`` the small-disk radius, ``m_s`` the small-disk mass, ``time`` the unit
R_s sqrt(m_s / k_B T_ref); temperatures are energies (k_B = 1). Counts (collisions, kicks)
and ratios (min_gap) carry no unit attribute.

Strings that H5MD gives a fixed-length type (author and creator names, the creator version,
the box boundary, unit and system) are written as fixed-length ASCII (``fixed_string``).
"""

from __future__ import annotations

import getpass

import h5py
import numpy as np

from evmd import __version__

H5MD_VERSION = (1, 1)
UNITS_MODULE_VERSION = (1, 0)
UNIT_SYSTEM = "evmd-reduced"
UNIT_SYMBOLS = ("R_s: small-disk radius; m_s: small-disk mass; time: R_s sqrt(m_s / k_B T_ref) "
                "(k_B = 1: temperatures are energies)")

LENGTH, MASS = "R_s", "m_s"
VELOCITY = "R_s time-1"
MOMENTUM = "m_s R_s time-1"
ENERGY = "m_s R_s+2 time-2"

# unit of each observable of evmd.operations.sampler (None: dimensionless)
OBSERVABLE_UNITS = {
    "time": "time",
    "kinetic_energy": ENERGY,
    "temperature": ENERGY, "temperature_small": ENERGY, "temperature_big": ENERGY,
    "momentum_x": MOMENTUM, "momentum_z": MOMENTUM,
    "collisions": None, "wall_collisions": None, "kicks": None,
    "collisions_small_small": None, "collisions_small_big": None, "collisions_big_big": None,
    "collisions_small_intruder": None, "collisions_big_intruder": None,
    "virial": "m_s R_s+2 time-1",
    "min_gap": None,
    "intruder_x": LENGTH, "intruder_z": LENGTH,
    "intruder_vx": VELOCITY, "intruder_vz": VELOCITY,
    "force_impulse_x": MOMENTUM,
}


def fixed_string(text: str) -> np.bytes_:
    """``text`` as a fixed-length ASCII string (h5py stores numpy bytes as H5T_STRING with
    a fixed size, ASCII character set, scalar dataspace)."""
    return np.bytes_(str(text).encode("ascii"))


def fixed_strings(texts, size: int | None = None) -> np.ndarray:
    """A 1-D array of fixed-length ASCII strings (e.g. the box boundary)."""
    data = [str(t).encode("ascii") for t in texts]
    size = size or max(len(d) for d in data)
    return np.array(data, dtype=f"S{size}")


def set_unit(obj, unit: str | None) -> None:
    """Attach the units module's ``unit`` attribute (nothing for a dimensionless value)."""
    if unit is not None:
        obj.attrs["unit"] = fixed_string(unit)


def _user() -> str:
    try:
        name = getpass.getuser()
    except Exception:  # no user database entry (containers)
        name = "unknown"
    return name.encode("ascii", "replace").decode("ascii")


def write_metadata(h5) -> None:
    """The /h5md group: versions, author, creator, and the units module."""
    md = h5.create_group("h5md")
    md.attrs["version"] = np.array(H5MD_VERSION, dtype=np.int32)
    md.create_group("author").attrs["name"] = fixed_string(_user())
    cr = md.create_group("creator")
    cr.attrs["name"] = fixed_string("evmd")
    cr.attrs["version"] = fixed_string(__version__)
    units = md.create_group("modules/units")
    units.attrs["version"] = np.array(UNITS_MODULE_VERSION, dtype=np.int32)
    units.attrs["system"] = fixed_string(UNIT_SYSTEM)
    units.attrs["symbols"] = fixed_string(UNIT_SYMBOLS)


def write_observables(group, arrays: dict, sample_interval: float) -> None:
    """One time-dependent element per column of ``arrays`` (name -> 1-D float64, one entry
    per sample, with the sample times in ``arrays["time"]``) in ``group``, sharing one
    ``step`` and one ``time`` dataset."""
    if not arrays:
        return
    if "time" not in arrays:
        raise ValueError(f"observables without a time column: {sorted(arrays)}")
    t = np.asarray(arrays["time"], dtype=np.float64)
    step = np.rint(t / float(sample_interval)).astype(np.int64)
    shared = None
    for name, values in arrays.items():
        if name == "time":
            continue
        el = group.create_group(name)
        if shared is None:
            shared = (el.create_dataset("step", data=step), el.create_dataset("time", data=t))
            set_unit(shared[1], OBSERVABLE_UNITS["time"])
        else:
            el["step"], el["time"] = shared  # hard links
        ds = el.create_dataset("value", data=np.asarray(values))
        set_unit(ds, OBSERVABLE_UNITS.get(name))


def read_observables(group) -> dict:
    """Inverse of write_observables: name -> 1-D array, ``time`` included. Also reads the
    layout of run files written before the observables were H5MD elements (one bare 1-D
    dataset per observable, ``time`` among them)."""
    out = {}
    for name, obj in group.items():
        if isinstance(obj, h5py.Dataset):  # the old layout: a bare column
            out[name] = obj[()]
        elif "value" in obj:
            out[name] = obj["value"][()]
            if "time" not in out and "time" in obj:
                out["time"] = obj["time"][()]
    return out
