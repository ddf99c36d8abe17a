"""Operations: what a Simulation triggers during a run (samplers, writers, progress)."""
