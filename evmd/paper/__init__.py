"""The paper's figures: experiment definitions (evmd.paper.experiments), the records they
are analysed from (evmd.paper.records) and the figure functions (evmd.paper.figures)."""

from evmd.paper.experiments import EXPERIMENTS, FIGURES, SCALES, Experiment, experiment

__all__ = ["EXPERIMENTS", "FIGURES", "SCALES", "Experiment", "experiment"]
