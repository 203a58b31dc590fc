"""Studies that chart a scene's accuracy against its cost (``magase study accuracy SCENE``).

* :mod:`.accuracy` -- the generic runner: vary each fidelity knob one at a time from the
  scene's default, record the key number and the wall time, the error against the most
  faithful variant (for a mesh: the extrapolated limit where the sequence converges), the
  Pareto front, one log-log chart;
* :mod:`.definitions` -- each scene's knobs, default, tolerance and key number.
"""
from .accuracy import AccuracyStudy, Knob, richardson
from .definitions import STUDIES
from . import more_studies  # noqa: F401,E402 (S4, A2: adds to STUDIES)

__all__ = ["AccuracyStudy", "Knob", "richardson", "STUDIES"]
