"""Experiments: sweeps of tasks × planners × contexts on an executor (inline, local processes, Ray), and reports."""

from phyplan.bench.experiment import Episode, Experiment, episodes, load_experiment
from phyplan.bench.sweep import load_records, sweep

__all__ = ["Episode", "Experiment", "episodes", "load_experiment", "load_records", "sweep"]
