"""Analysis of runs: statistics with error bars (statistics, fits), the run summary,
structure, plots, and the measurements of the paper's figures: profiles along x (profiles),
the momentum front (front), the pulled intruder with its stationarity check (intruder) and
the force-velocity relation (response). Import those modules directly
(``from evmd.analysis import front``): they are not loaded with ``import evmd``."""

from evmd.analysis.statistics import Estimate, blocking_sem, ensemble_mean, mean_sem, rate_estimate

__all__ = ["Estimate", "blocking_sem", "ensemble_mean", "mean_sem", "rate_estimate"]
