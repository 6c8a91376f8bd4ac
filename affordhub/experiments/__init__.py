"""Experiments made of the whole pipeline: `table2` reproduces the paper's Table II in the simulator."""

from affordhub.experiments.table2 import BUDGETS, ExperimentError, Table2Options, run_table2

__all__ = ["BUDGETS", "ExperimentError", "Table2Options", "run_table2"]
