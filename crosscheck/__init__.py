"""crosscheck: evmd's hard disks against time-stepped soft granular disks in LAMMPS.

    crosscheck run temperature --out cc-T --quick      # command line
    from crosscheck import runner, datafile, analysis   # building blocks

Importing the package does not load LAMMPS; crosscheck.lammps_env does that on first use
(preloading the wheel's libmpi, no environment variables needed).
"""

__all__ = ["analysis", "cases", "contact", "datafile", "driving", "lammps_env", "readback",
           "runner", "states"]
