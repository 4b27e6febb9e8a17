r"""What one slider move computes, off the event loop: the page's whole new state.

:func:`compute_update` builds the design from the slider values, lists its robot-constraint
violations, runs (or takes from the cache) the macro preview, reads the objectives at the time
slider's output time and at the end, and renders the field. The page only shows the
:class:`Update`; nothing here touches a widget, so it is tested without a browser or a server.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from adrswarm.app.controls import Control, build
from adrswarm.app.figure import ROBOTS, field_choices, field_png, opening_view
from adrswarm.app.objectives import values_at
from adrswarm.app.preview import Preview
from adrswarm.app.sources import KNOWN_ERRORS, one_line
from adrswarm.app.violations import violations
from adrswarm.design.variables import InfeasibleDesign
from adrswarm.scenario import Scenario

__all__ = ["Update", "compute_update", "nearest_time"]


@dataclass(frozen=True)
class Update:
    """The page's state after a move.

    design : the Scenario of the slider values (None when they are refused; ``problems`` says why).
    violations : robot limits the design breaks. times : the preview's output times [time].
    time : the output time shown; at_time / at_end : objective values there and at the end.
    choice : the field shown. png : the field figure. preview_seconds / total_seconds : wall time of the preview run (0
    from the cache) and of the whole update [s]; cached : the preview came from the cache.
    """

    design: Scenario | None
    problems: tuple[str, ...] = ()
    violations: tuple[str, ...] = ()
    times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    time: float = math.nan
    at_time: dict = field(default_factory=dict)
    at_end: dict = field(default_factory=dict)
    png: bytes | None = None
    preview_seconds: float = 0.0
    total_seconds: float = 0.0
    cached: bool = False
    choice: str = ROBOTS

    @property
    def ok(self) -> bool:
        return self.design is not None and not self.problems


def nearest_time(times: np.ndarray, t: float | None) -> float:
    """The output time nearest to ``t`` (None: the last)."""
    if t is None or not math.isfinite(t):
        return float(times[-1])
    return float(times[int(np.argmin(np.abs(times - t)))])


def compute_update(
    scenario: Scenario,
    controls: Sequence[Control],
    values: Mapping[str, float],
    preview: Preview,
    time: float | None = None,
    choice: str | None = "",
    describe: Callable[[BaseException], str] = one_line,
) -> Update:
    """The page's state for slider ``values`` on ``scenario``: see :class:`Update`.

    time : the output time to show (the nearest preview output; None: the last); choice : the
    field shown (:func:`adrswarm.app.figure.field_choices`); None: the page's opening view, field
    and time chosen from the preview (:func:`adrswarm.app.figure.opening_view`). Bad values and a model that refuses
    the design give an Update with ``problems`` (worded by ``describe``), never an exception.
    """
    start = _time.perf_counter()
    try:
        design = build(scenario, controls, values)
    except InfeasibleDesign as exc:
        return Update(None, tuple(exc.reasons), total_seconds=_time.perf_counter() - start)
    found = tuple(violations(design))
    cached = preview.cached(design) is not None
    run_start = _time.perf_counter()
    try:
        result = preview.run(design)
    except KNOWN_ERRORS as exc:
        return Update(design, (describe(exc),), found, total_seconds=_time.perf_counter() - start)
    preview_seconds = 0.0 if cached else _time.perf_counter() - run_start
    times = np.asarray(result["time"].values, dtype=float)
    if choice is None:
        choice, time = opening_view(design, result)
    choice = choice if choice in field_choices(design) else ROBOTS
    shown = nearest_time(times, time)
    png = field_png(result, design, choice, shown)
    return Update(
        design,
        (),
        found,
        times,
        shown,
        values_at(result, design, shown),
        values_at(result, design, None),
        png,
        preview_seconds,
        _time.perf_counter() - start,
        cached,
        choice,
    )
