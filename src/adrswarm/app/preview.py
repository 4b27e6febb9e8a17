r"""The interactive preview: a coarser macro run of the design, cached by scenario.

A slider move must show its effect within about a second, and the pollination flight at the
scenario's own resolution (finite volumes with ``refine = 8`` cells per output cell per axis,
63 output times) costs more than that. The preview therefore runs the macro model with
:class:`PreviewSettings`: fewer finite-volume cells per output cell and at most ``max_outputs``
output times (every k-th of the scenario's, and its last). Objectives read from the preview are
those of that run; the micro verification's prediction is the macro model at the scenario's own
settings (:mod:`adrswarm.app.verification`). Results are kept in a small LRU cache keyed by the
scenario hash, so going back to a slider position costs nothing.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import xarray as xr

from adrswarm.scenario import Scenario

__all__ = ["PreviewSettings", "Preview"]


@dataclass(frozen=True)
class PreviewSettings:
    """How the preview differs from the scenario's own macro run.

    refine : finite-volume cells per output cell along each axis (method "fv" only; the other
        macro methods run as the scenario states). max_outputs : at most this many output times.
    """

    refine: int = 2
    max_outputs: int = 32

    def __post_init__(self):
        if self.refine < 1:
            raise ValueError(f"refine must be >= 1, got {self.refine}")
        if self.max_outputs < 2:
            raise ValueError(f"max_outputs must be >= 2, got {self.max_outputs}")

    def apply(self, scenario: Scenario) -> Scenario:
        """The scenario the preview runs."""
        times = scenario.output_times()
        if len(times) > self.max_outputs:
            stride = -(-(len(times) - 1) // (self.max_outputs - 1))  # ceil: at most max_outputs with the last
            kept = times[::stride]
            if kept[-1] != times[-1]:
                kept = np.append(kept, times[-1])
            time = {**scenario.time.model_dump(), "output_times": kept.tolist(), "output_every": None}
            scenario = scenario.replace(time=time)
        if scenario.options.macro.method == "fv" and scenario.options.macro.fv.refine > self.refine:
            scenario = scenario.with_options("macro", fv={"refine": self.refine})
        return scenario

    def describe(self, scenario: Scenario) -> str:
        """One sentence for the page: what the preview runs."""
        run = self.apply(scenario)
        method = run.options.macro.method
        resolution = f"finite volumes, refine = {run.options.macro.fv.refine}" if method == "fv" else f"method {method}"
        own = scenario.options.macro.fv.refine if method == "fv" else None
        against = f" (the scenario's own: refine = {own}, " if own is not None else " ("
        return (
            f"Preview: macro model, {resolution}{against}{len(scenario.output_times())} outputs), "
            f"{len(run.output_times())} output times."
        )


class Preview:
    """Macro runs of designs at the preview settings, cached (LRU, ``size`` entries, thread-safe)."""

    def __init__(self, settings: PreviewSettings | None = None, size: int = 32):
        self.settings = settings or PreviewSettings()
        self.size = int(size)
        self._cache: OrderedDict[str, xr.Dataset] = OrderedDict()
        self._lock = threading.Lock()

    def cached(self, scenario: Scenario) -> xr.Dataset | None:
        key = scenario.hash
        with self._lock:
            if key in self._cache:
                self._cache.move_to_end(key)
                return self._cache[key]
        return None

    def run(self, scenario: Scenario) -> xr.Dataset:
        """The preview Result of ``scenario`` (from the cache when it was run before)."""
        from adrswarm.simulate import simulate

        hit = self.cached(scenario)
        if hit is not None:
            return hit
        result = simulate(self.settings.apply(scenario), model="macro")
        with self._lock:
            self._cache[scenario.hash] = result
            while len(self._cache) > self.size:
                self._cache.popitem(last=False)
        return result
