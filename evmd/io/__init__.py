"""Files: the run file (HDF5 with H5MD trajectory), checkpoints, state files, exports."""
