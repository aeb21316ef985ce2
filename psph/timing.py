"""Wall time by phase of a step, summed over a run (docs/performance.md).

A :class:`PhaseTimer` attributes the wall time between consecutive calls to the phase named
in the later call, so a step is timed as a sequence of laps with no nesting and no per-call
objects (a lap costs about a microsecond against steps of milliseconds).  The simulation
laps its phases; ``summary.json`` reports the sums (``phase_s``) and ``psph bench`` and
``launch/performance.py`` turn them into the per-phase table.
"""
import time

#: The phases of a step, in the order a step runs them (docs/performance.md says what each
#: holds).  ``halo`` includes the wait for the neighbouring ranks.
PHASES = ("reorder", "halo", "bin", "ghost_mls", "ghost_fill", "rates", "time_step",
          "diffusion", "update", "post", "gauges")


class PhaseTimer:
    """Sums of wall time per phase; ``mark()`` starts a lap, ``lap(name)`` ends it."""

    def __init__(self):
        self.seconds = dict.fromkeys(PHASES, 0.0)
        self._t = time.perf_counter()

    def mark(self):
        """Start timing from now (time since the previous lap is not attributed)."""
        self._t = time.perf_counter()

    def lap(self, name):
        """Add the time since the previous ``mark``/``lap`` to phase ``name``."""
        now = time.perf_counter()
        self.seconds[name] = self.seconds.get(name, 0.0) + (now - self._t)
        self._t = now

    def reset(self):
        """Zero every phase (a benchmark's warm-up is not counted)."""
        self.seconds = dict.fromkeys(self.seconds, 0.0)
        self.mark()

    def total(self):
        """Sum over the phases (s)."""
        return sum(self.seconds.values())
