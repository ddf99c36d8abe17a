"""Analysis of runs: statistics with error bars, the run summary, structure, plots."""

from evmd.analysis.statistics import Estimate, blocking_sem, ensemble_mean, mean_sem, rate_estimate

__all__ = ["Estimate", "blocking_sem", "ensemble_mean", "mean_sem", "rate_estimate"]
