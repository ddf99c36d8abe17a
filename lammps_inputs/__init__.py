"""Parameterised LAMMPS input files of the crosscheck (installed as package data so that a
non-editable install finds them; crosscheck.lammps_env.input_dir locates this directory)."""
