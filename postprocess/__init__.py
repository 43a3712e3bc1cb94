"""Analysis of run folders (Pähtz & Durán 2020 profiles, transport numbers, scaling law, figures).

Reads files only; never imports the simulation, its kernels or ``Simulation``. ``analyze(run_dirs, out_dir,
**options)`` writes what ``demcouple analyze`` writes and returns what it wrote.
"""
from .analysis import AnalysisInputError, analyze
from .laws import paper_rate, paper_rate_slope
from .profiles import BinningRule, Profiles, compute_profiles
from .reader import RunData, read_run
from .scaling import FitValue, ScalingFit, fit_scaling
from .transport import TransportResult, analyze_run, analyze_samples

__all__ = ["analyze", "AnalysisInputError", "BinningRule", "Profiles", "compute_profiles", "RunData", "read_run",
           "TransportResult", "analyze_run", "analyze_samples", "FitValue", "ScalingFit", "fit_scaling", "paper_rate",
           "paper_rate_slope"]
