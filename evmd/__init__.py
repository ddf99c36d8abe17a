"""evmd: event-driven MD of driven granular hard disks with friction and a pulled intruder.

Model: Fiege, Grob & Zippelius, "Dynamics of an Intruder in Dense Granular Fluids". Units:
R_s = 1 (small-disk radius), m_s = 1 (small-disk mass), k_B T = 1 at the reference temperature.

    import evmd
    sim = evmd.Simulation({"system": {"n": 1000, "packing_fraction": 0.5}}, seed=7)
    sim.run(duration=10.0)
    evmd.run({"run": {"duration": 5}}, "out/")   # the CLI's `evmd run` as a function
    evmd.resume("out/", until=10.0)               # `evmd resume`: continue or extend, bitwise
"""

__version__ = "0.1.0"

from evmd import analysis  # noqa: E402
from evmd.analysis.summary import summarize  # noqa: E402
from evmd.config import Config, ConfigError, load_config  # noqa: E402
from evmd.io.runfile import RunData, RunFileError  # noqa: E402
from evmd.jobs.run import RunExistsError, resume, run  # noqa: E402
from evmd.model import theory  # noqa: E402
from evmd.model.state import Box, State  # noqa: E402
from evmd.operations.sampler import ObservableRecorder, Sampler  # noqa: E402
from evmd.simulation import Simulation, SimulationError  # noqa: E402

__all__ = [
    "Box", "Config", "ConfigError", "ObservableRecorder", "RunData", "RunExistsError", "Sampler",
    "RunFileError", "Simulation", "SimulationError", "State", "analysis", "load_config", "resume", "run",
    "summarize", "theory",
]
