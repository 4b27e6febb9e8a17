r"""Pieces every reproduction step shares: the context of a run, the section record that the
report is written from, and small numerical helpers (peaks, level crossings, power-law fits).

A step returns a :class:`Section`: its figures, its tables (measured numbers beside the
paper's), its checks (a claim of the paper, what was measured, and whether it holds) and notes.
Sections are saved as JSON, so the report can be rebuilt without rerunning anything.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr

from adrswarm.plot import save_figure
from adrswarm.reproduce.plan import Plan
from adrswarm.reproduce.runs import Run, load

__all__ = ["Context", "Section", "Table", "Check", "MissingRun", "peak", "crossing", "power_fit", "sci", "number"]


class MissingRun(KeyError):
    """A step needs a run that was not executed or failed; ``key`` names it."""

    def __init__(self, key: str, reason: str):
        super().__init__(key)
        self.key, self.reason = key, reason

    def __str__(self) -> str:
        return f"run {self.key} is missing: {self.reason}"


@dataclass
class Table:
    """A table of the report: ``columns`` names, ``rows`` of numbers or text."""

    caption: str
    columns: list[str]
    rows: list[list]


@dataclass
class Check:
    """One claim of the paper: what it says, what was measured here, and whether they agree
    (``None``: not comparable, e.g. a machine-dependent time)."""

    claim: str
    paper: str
    measured: str
    matched: bool | None
    why: str = ""


@dataclass
class Section:
    """One step's contribution to the report."""

    id: str
    title: str
    intro: str = ""
    figures: list[tuple[str, str]] = field(default_factory=list)
    tables: list[Table] = field(default_factory=list)
    checks: list[Check] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    wall_s: float = 0.0

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=1, default=_jsonable)

    @classmethod
    def from_json(cls, text: str) -> Section:
        data = json.loads(text)
        data["tables"] = [Table(**t) for t in data["tables"]]
        data["checks"] = [Check(**c) for c in data["checks"]]
        data["figures"] = [tuple(f) for f in data["figures"]]
        return cls(**data)


def _jsonable(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON-serialisable: {type(value).__name__}")


@dataclass
class Context:
    """Where a reproduction writes (``out/results``, ``out/figures``, ``out/sections``), its plan,
    and the saved runs by key."""

    out: Path
    plan: Plan
    paths: dict[str, Path] = field(default_factory=dict)
    failures: dict[str, str] = field(default_factory=dict)
    progress: bool = True
    stand_in: dict[str, str] = field(default_factory=dict)

    @property
    def figures(self) -> Path:
        return self.out / "figures"

    @property
    def results(self) -> Path:
        return self.out / "results"

    @property
    def sections(self) -> Path:
        return self.out / "sections"

    def get(self, run: Run) -> xr.Dataset:
        """The saved Result of ``run`` (it must have been executed)."""
        if run.key not in self.paths:
            raise MissingRun(run.key, self.failures.get(run.key, "not executed"))
        return load(self.paths[run.key])

    def save(self, fig, name: str) -> str:
        save_figure(fig, self.figures / name)
        return name


def peak(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Location and value of the maximum of sampled ``y(x)``: the grid maximum refined by the
    vertex of the parabola through it and its two neighbours (the grid point at an end)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    i = int(np.nanargmax(y))
    if 0 < i < len(x) - 1:
        x0, x1, x2 = x[i - 1 : i + 2]
        y0, y1, y2 = y[i - 1 : i + 2]
        den = (x0 - x1) * (x0 - x2) * (x1 - x2)
        a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / den
        b = (x2**2 * (y0 - y1) + x1**2 * (y2 - y0) + x0**2 * (y1 - y2)) / den
        if a < 0:
            xv = -b / (2 * a)
            c = y1 - a * x1**2 - b * x1
            return float(xv), float(a * xv**2 + b * xv + c)
    return float(x[i]), float(y[i])


def crossing(x: np.ndarray, y: np.ndarray, level: float, after: float | None = None) -> float | None:
    """First ``x`` (linear interpolation) where ``y`` goes from above ``level`` to below it, at or
    after ``after``; None if it never does."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    for i in range(len(x) - 1):
        if y[i] >= level > y[i + 1]:
            xc = float(x[i] + (level - y[i]) * (x[i + 1] - x[i]) / (y[i + 1] - y[i]))
            if after is None or xc >= after:
                return xc
    return None


def power_fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Least-squares ``y = c x^p`` in log-log: returns (p, c)."""
    p, logc = np.polyfit(np.log(np.asarray(x, float)), np.log(np.asarray(y, float)), 1)
    return float(p), float(math.exp(logc))


def sci(value: float | None, digits: int = 3) -> str:
    """A number as text for prose (``'n/a'`` for None)."""
    if value is None:
        return "n/a"
    return f"{value:.{digits}g}"


def number(value) -> float:
    """A table cell from a numpy scalar (a plain float)."""
    return float(value)
