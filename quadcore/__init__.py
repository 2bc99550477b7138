"""quadcore — the numerical core of formation-designer.

Model (``model``, ``params``), controller (``controller``), tracks (``tracks``), formations
(``formations``), start states (``start``), simulators (``simulate``), metrics (``metrics``) and
the serialisable scenario tying them together (``scenario``). Pure numpy/scipy/python-control
and numba; it never imports the app layer.
"""

from .controller import CHAINS, ControllerDesign, Poles, design
from .errors import InputError
from .flight import Flight, prepare, run
from .formations import SHAPES, Formation
from .metrics import FlightMetrics, Limits, flight_metrics
from .model import hover_linearization
from .params import QuadParams
from .scenario import Scenario
from .simulate import FlightResult, Model, PreparedFlight, fly, simulate
from .start import START_KINDS, Start
from .tracks import TRACKS, make_track

__all__ = [
    "CHAINS", "ControllerDesign", "Poles", "design", "InputError", "SHAPES", "Formation",
    "FlightMetrics", "Limits", "flight_metrics", "hover_linearization", "QuadParams", "Flight",
    "Scenario", "run", "prepare", "FlightResult", "Model", "PreparedFlight", "fly", "simulate", "START_KINDS", "Start", "TRACKS",
    "make_track",
]
