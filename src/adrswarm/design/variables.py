r"""Decision variables: named parameters, how they reach a Scenario, their bounds and ties.

A variable is addressed by name. For a built-in scenario a simple name is an argument of its
function (``k``, ``v``, ``D``, ``n_robots`` of :func:`adrswarm.scenarios.pollination`); a dotted
path addresses any value of the scenario's TOML form, with ``[i]`` for a list entry and ``[*]``
(or ``.*`` for a table) for every entry: ``motions.flight.D_act``, ``reactions[*].k``,
``motions.flight.velocity[0]``. :class:`ScenarioTemplate` turns an assignment
``{name: value}`` into a validated Scenario.

The flight-speed constraint of docs/model.md 5.3, ``max|v| + 2 sigma / dt = v_max`` with
``sigma = sqrt(2 D dt)``, ties ``D`` to ``v``: :class:`FlightSpeedTie` sets each motion's
``D_act`` so that the robots fly exactly at ``v_max`` (inequality constraints on the policy are
checked by :mod:`adrswarm.policy`).
"""

from __future__ import annotations

import inspect
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from adrswarm.scenario import Scenario, ScenarioError

__all__ = [
    "Variable",
    "ScenarioTemplate",
    "FlightSpeedTie",
    "InfeasibleDesign",
    "parse_path",
    "set_path",
    "as_template",
]

_TOKEN = re.compile(r"\.?([A-Za-z_][A-Za-z0-9_]*|\*)|\[(\*|\d+)\]")


class InfeasibleDesign(ValueError):
    """A point of the design space that cannot be built or flown; ``reasons`` says why."""

    def __init__(self, reasons: list[str]):
        self.reasons = list(reasons)
        super().__init__("; ".join(self.reasons))


@dataclass(frozen=True)
class Variable:
    """A decision variable with bounds ``[lower, upper]`` in its own units.

    targets : the names or paths it sets (default: its own name); one variable may set several,
        e.g. the rate constants of two reactions that must stay equal.
    log : search in log space (optimizers), for rate constants spanning decades.
    """

    name: str
    lower: float
    upper: float
    targets: tuple[str, ...] = ()
    log: bool = False

    def __post_init__(self):
        if not (math.isfinite(self.lower) and math.isfinite(self.upper)) or self.lower >= self.upper:
            raise ValueError(
                f"variable {self.name}: bounds must be finite with lower < upper, got [{self.lower}, {self.upper}]"
            )
        if self.log and self.lower <= 0:
            raise ValueError(f"variable {self.name}: log=True needs lower > 0, got {self.lower}")
        if not self.targets:
            object.__setattr__(self, "targets", (self.name,))

    def to_unit(self, value: float) -> float:
        """Map a value to [0, 1] (log-scaled when ``log``)."""
        if self.log:
            return (math.log(value) - math.log(self.lower)) / (math.log(self.upper) - math.log(self.lower))
        return (value - self.lower) / (self.upper - self.lower)

    def from_unit(self, u: float) -> float:
        """Inverse of :meth:`to_unit`, clipped into the bounds."""
        u = min(max(float(u), 0.0), 1.0)
        if self.log:
            value = math.exp(math.log(self.lower) + u * (math.log(self.upper) - math.log(self.lower)))
        else:
            value = self.lower + u * (self.upper - self.lower)
        return min(max(value, self.lower), self.upper)  # rounding must never step outside the bounds


def parse_path(path: str) -> list[str | int]:
    """``"reactions[*].k"`` to ``["reactions", "*", "k"]``; list indices become ints."""
    parts: list[str | int] = []
    pos = 0
    while pos < len(path):
        m = _TOKEN.match(path, pos)
        if m is None or (pos == 0 and path.startswith(".")):
            raise ValueError(
                f"cannot parse the path {path!r} at {path[pos:]!r}; use names, [i] and [*], e.g. reactions[*].k"
            )
        name, index = m.groups()
        parts.append(name if name is not None else ("*" if index == "*" else int(index)))
        pos = m.end()
    if not parts:
        raise ValueError("empty path")
    return parts


def set_path(data, path: str, value) -> int:
    """Set ``value`` at ``path`` in nested dicts/lists, in place; returns how many entries were set.

    Raises ``KeyError`` naming the first part of the path that does not exist.
    """
    parts = parse_path(path)

    def walk(node, i: int, where: str) -> int:
        key = parts[i]
        last = i == len(parts) - 1
        if key == "*":
            keys = (
                list(node.keys())
                if isinstance(node, dict)
                else list(range(len(node)))
                if isinstance(node, list)
                else None
            )
            if keys is None or not keys:
                raise KeyError(f"{where or path}: nothing to match [*] against")
        elif isinstance(key, int):
            if not isinstance(node, list) or key >= len(node):
                size = len(node) if isinstance(node, list) else "no"
                raise KeyError(f"{where}[{key}] does not exist ({size} entries)")
            keys = [key]
        else:
            if not isinstance(node, dict) or key not in node:
                have = ", ".join(map(str, node)) if isinstance(node, dict) else type(node).__name__
                raise KeyError(f"{(where + '.') if where else ''}{key} does not exist (there: {have})")
            keys = [key]
        n = 0
        for k in keys:
            sub = f"{where}[{k}]" if isinstance(k, int) else (f"{where}.{k}" if where else k)
            if last:
                node[k] = value
                n += 1
            else:
                n += walk(node[k], i + 1, sub)
        return n

    return walk(data, 0, "")


def _is_path(name: str) -> bool:
    return "." in name or "[" in name


@dataclass(frozen=True)
class ScenarioTemplate:
    """A scenario with some values left open: ``build({name: value})`` gives a Scenario.

    Either a built-in (``builtin`` name and its fixed keyword ``arguments``) or a base Scenario
    (``base``; e.g. loaded from TOML), whose values are then changed by dotted paths only.
    """

    builtin: str | None = None
    arguments: Mapping = field(default_factory=dict)
    base: Scenario | None = None

    def __post_init__(self):
        if (self.builtin is None) == (self.base is None):
            raise ValueError("give exactly one of builtin (a name) or base (a Scenario)")
        object.__setattr__(self, "arguments", dict(self.arguments))

    @classmethod
    def from_arg(cls, spec: str, params: tuple[str, ...] = ()) -> ScenarioTemplate:
        """From a CLI argument: a built-in name (``--param`` values fixed) or a TOML file."""
        from pathlib import Path

        from adrswarm.scenarios import BUILTINS, parse_assignments, scenario_from_arg

        if spec in BUILTINS and not Path(spec).exists():
            template = cls(builtin=spec, arguments=parse_assignments(params, "--param"))
            template.build({})  # validate the fixed arguments before any work
            return template
        return cls(base=scenario_from_arg(spec, params))

    def builtin_arguments(self) -> tuple[str, ...]:
        """The simple names a built-in accepts (empty for a base scenario)."""
        if self.builtin is None:
            return ()
        from adrswarm.scenarios import BUILTINS

        return tuple(inspect.signature(BUILTINS[self.builtin]).parameters)

    def check_names(self, names) -> list[str]:
        """A problem line for every name that cannot address this template."""
        problems = []
        allowed = self.builtin_arguments()
        for name in names:
            if _is_path(name):
                try:
                    parse_path(name)
                except ValueError as exc:
                    problems.append(str(exc))
            elif self.builtin is None:
                problems.append(
                    f"{name!r}: simple names address arguments of built-in scenarios; for a scenario file use a "
                    "dotted path such as reactions[*].k or motions.flight.D_act"
                )
            elif name not in allowed:
                problems.append(
                    f"{name!r} is not an argument of the built-in {self.builtin!r}; it takes {', '.join(allowed)}"
                )
        return problems

    def build(self, assignment: Mapping[str, float]) -> Scenario:
        """The Scenario with ``assignment`` applied; raises :class:`InfeasibleDesign` with every
        reason the values do not make a valid scenario."""
        problems = self.check_names(assignment)
        if problems:
            raise InfeasibleDesign(problems)
        simple = {k: v for k, v in assignment.items() if not _is_path(k)}
        paths = {k: v for k, v in assignment.items() if _is_path(k)}
        try:
            if self.builtin is not None:
                from adrswarm.scenarios import builtin

                scenario = builtin(self.builtin, **{**self.arguments, **simple})
            else:
                scenario = self.base
            if not paths:
                return scenario
            data = scenario.to_dict()
            for path, value in paths.items():
                set_path(data, path, _plain(value))
            return Scenario.from_dict(data)
        except ScenarioError as exc:
            raise InfeasibleDesign(exc.problems) from None
        except (KeyError, ValueError, TypeError) as exc:
            raise InfeasibleDesign([str(exc).strip("'\"")]) from None

    def describe(self) -> str:
        if self.builtin is not None:
            args = ", ".join(f"{k}={v!r}" for k, v in self.arguments.items())
            return f"{self.builtin}({args})"
        return f"scenario {self.base.name!r} ({self.base.hash[:12]})"


def _plain(value):
    """numpy scalars to Python numbers (TOML and pydantic want plain types)."""
    if isinstance(value, np.generic):
        return value.item()
    return value


def as_template(scenario) -> ScenarioTemplate:
    """A template from a template, a Scenario, or a built-in name."""
    if isinstance(scenario, ScenarioTemplate):
        return scenario
    if isinstance(scenario, Scenario):
        return ScenarioTemplate(base=scenario)
    if isinstance(scenario, str):
        return ScenarioTemplate(builtin=scenario)
    raise TypeError(f"expected a Scenario, a ScenarioTemplate or a built-in name, got {type(scenario).__name__}")


@dataclass(frozen=True)
class FlightSpeedTie:
    r"""Set ``D_act`` of each motion so that ``max|v| + 2 sigma / dt = max_speed`` (docs/model.md 5.3).

    ``sigma = (max_speed - max|v|) dt / 2`` and ``D = sigma^2 / (2 dt)``; ``D_act = D - D_inh``.
    A motion faster than ``max_speed``, or whose ``D`` would fall below ``D_inh``, makes the point
    infeasible. motions : names of the motions tied (default: every motion).
    """

    max_speed: float
    motions: tuple[str, ...] | None = None

    def __post_init__(self):
        if not self.max_speed > 0:
            raise ValueError(f"max_speed must be > 0, got {self.max_speed}")

    def apply(self, scenario: Scenario) -> Scenario:
        from adrswarm.probe import max_speed

        names = tuple(scenario.motions) if self.motions is None else self.motions
        reasons = []
        data = scenario.to_dict()
        dt = scenario.time.dt
        for name in names:
            if name not in scenario.motions:
                reasons.append(f"flight-speed tie: no motion {name!r} (motions: {', '.join(scenario.motions)})")
                continue
            motion = scenario.motions[name]
            speed = max_speed(scenario, motion)
            if speed > self.max_speed:
                reasons.append(f"motion {name}: max|v| = {speed:.6g} exceeds the top flight speed {self.max_speed:.6g}")
                continue
            sigma = (self.max_speed - speed) * dt / 2.0
            D = sigma**2 / (2.0 * dt)
            if D < motion.D_inh:
                reasons.append(
                    f"motion {name}: the flight-speed limit leaves D = {D:.6g}, below the inherent noise "
                    f"D_inh = {motion.D_inh:.6g}"
                )
                continue
            data["motions"][name]["D_act"] = D - motion.D_inh
        if reasons:
            raise InfeasibleDesign(reasons)
        return Scenario.from_dict(data)
