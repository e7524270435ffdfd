"""`acv sweep`: Monte Carlo and parameter sweeps of `acv sim`'s closed loop on Dask. The sweep
file and its rows (spec), one run (runs), the engine that farms them out and keeps the table
(engine), and the summary figure (summary)."""

from controller_runtime.sweep.engine import SweepReport, run_sweep
from controller_runtime.sweep.spec import SweepSpec, load_sweep

__all__ = ["SweepReport", "SweepSpec", "load_sweep", "run_sweep"]
