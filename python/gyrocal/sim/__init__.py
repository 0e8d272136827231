"""Reference simulator of a gimballed platform INS under gyro-axis dither (SPEC §8).

Pure numpy/scipy; does not need the compiled extension.  See docs/simulator.md.
"""
try:
    import scipy  # noqa: F401 - the simulator's one optional dependency, checked up front
except ImportError:
    raise ImportError("the simulator needs scipy: pip install 'gyrocal[sim]'") from None

from .records import SimExperiment, SimSession, SimTruth
from .scenarios import SimParams, scenario_names, scenario_params
from .session_files import write_session
from .simulator import simulate
from .version import SIM_VERSION

__version__ = SIM_VERSION
__all__ = ["SimExperiment", "SimTruth", "SimSession", "SimParams", "scenario_names",
           "scenario_params", "simulate", "write_session", "SIM_VERSION"]
