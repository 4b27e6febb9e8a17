r"""Controls from text, as the command line gives them (``adrswarm optimize --method gradient``).

* field: ``TARGET=GRID:LOW:HIGH[:START]``, e.g. ``v.flight.x=x8,y3,t4:1:8.2`` (the x velocity of
  motion ``flight`` on 8 x 3 cells of the domain in 4 intervals of the run, piecewise constant)
  or ``k=x4:0.5:60`` (one k for every reaction, 4 cells along x) or ``k.0,1=x2:0:10``;
* constant: ``k=LOW:HIGH[:START]``, ``k.0,3=...`` or ``D_act.MOTION=LOW:HIGH[:START]``;
* limit: ``OBJECTIVE<=BOUND`` or ``OBJECTIVE>=BOUND``, e.g. ``eta_waste@6.2<=0.3``.

START defaults to the scenario's own value where it is a number inside the bounds, else the
middle of the bounds. Every error is one line naming the text and what is allowed.
"""

from __future__ import annotations

import numpy as np

from adrswarm.adjoint.controls import AXES, Constant, ControlField

__all__ = ["parse_field", "parse_constant", "parse_limit"]


def _bounds(spec: str, text: str):
    parts = text.split(":")
    if len(parts) not in (2, 3):
        raise ValueError(f"{spec!r}: give LOW:HIGH[:START] after the grid, got {text!r}")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"{spec!r}: bounds and start must be numbers, got {text!r}") from None
    if not values[0] < values[1]:
        raise ValueError(f"{spec!r}: LOW must be below HIGH, got {values[0]:g} and {values[1]:g}")
    return values[0], values[1], (values[2] if len(values) == 3 else None)


def _reactions(spec: str, target: str, scenario) -> tuple[int, ...]:
    _, _, rest = target.partition(".")
    n = len(scenario.reactions)
    if not rest:
        return tuple(range(n))
    try:
        out = tuple(int(r) for r in rest.split(","))
    except ValueError:
        raise ValueError(f"{spec!r}: reactions are indices, k.0,1 (0 to {n - 1}), got {rest!r}") from None
    if any(not 0 <= r < n for r in out):
        raise ValueError(f"{spec!r}: reaction indices must lie in [0, {n - 1}], got {list(out)}")
    return out


def _start(low, high, start, current):
    if start is not None:
        return start
    if isinstance(current, (int, float)) and low <= current <= high:
        return float(current)
    return 0.5 * (low + high)


def parse_field(spec: str, scenario) -> ControlField:
    """A :class:`ControlField` from ``TARGET=GRID:LOW:HIGH[:START]`` (module docstring)."""
    target, eq, rest = spec.partition("=")
    grid, _, bounds = rest.partition(":")
    if not eq or not grid:
        raise ValueError(f"{spec!r}: write TARGET=GRID:LOW:HIGH[:START], e.g. v.flight.x=x8,y3,t4:1:8.2")
    low, high, start = _bounds(spec, bounds)
    axes, counts = [], []
    for item in grid.split(","):
        a, n = item[:1], item[1:]
        if a not in AXES or not n.isdigit() or int(n) < 1:
            raise ValueError(f"{spec!r}: each grid entry is an axis and a cell count (x8, t4), got {item!r}")
        if a != "t" and AXES.index(a) >= scenario.dim:
            raise ValueError(f"{spec!r}: axis {a} is not an axis of this {scenario.dim}-D scenario")
        axes.append(a)
        counts.append(int(n))
    order = sorted(range(len(axes)), key=lambda i: AXES.index(axes[i]))
    axes, counts = [axes[i] for i in order], [counts[i] for i in order]
    coords = []
    for a, n in zip(axes, counts):
        if a == "t":
            lo, hi = 0.0, scenario.time.t_end
        else:
            lo, hi = scenario.domain.lower[AXES.index(a)], scenario.domain.upper[AXES.index(a)]
        coords.append(np.linspace(lo, hi, n + 1))
    head = target.strip()
    if head.startswith("v."):
        parts = head.split(".")
        if len(parts) != 3 or parts[2] not in AXES[:3]:
            raise ValueError(f"{spec!r}: a velocity target is v.MOTION.AXIS, e.g. v.flight.x, got {head!r}")
        motion, axis = parts[1], AXES.index(parts[2])
        if motion not in scenario.motions:
            raise ValueError(f"{spec!r}: no motion {motion!r} (motions: {', '.join(scenario.motions)})")
        if axis >= scenario.dim:
            raise ValueError(f"{spec!r}: axis {parts[2]} is not an axis of this {scenario.dim}-D scenario")
        current = scenario.motions[motion].velocity[axis]
        full = ("velocity", motion, axis)
    elif head == "k" or head.startswith("k."):
        reactions = _reactions(spec, head, scenario)
        current = scenario.reactions[reactions[0]].k
        full = ("rate", reactions)
    else:
        raise ValueError(f"{spec!r}: the target is v.MOTION.AXIS or k[.R1,R2,...], got {head!r}")
    value = _start(low, high, start, current)
    return ControlField(
        full, tuple(axes), tuple(coords), np.full(counts, value), "constant", low, high, name=head.replace(".", "_")
    )


def parse_constant(spec: str, scenario) -> Constant:
    """A :class:`Constant` from ``k[.R,...]=LOW:HIGH[:START]`` or ``D_act.MOTION=...``."""
    target, eq, bounds = spec.partition("=")
    if not eq:
        raise ValueError(f"{spec!r}: write k=LOW:HIGH[:START] or D_act.MOTION=LOW:HIGH[:START]")
    low, high, start = _bounds(spec, bounds)
    head = target.strip()
    if head == "k" or head.startswith("k."):
        reactions = _reactions(spec, head, scenario)
        return Constant(
            ("k", reactions),
            _start(low, high, start, scenario.reactions[reactions[0]].k),
            low,
            high,
            name=head.replace(".", "_"),
        )
    if head.startswith("D_act."):
        motion = head.split(".", 1)[1]
        if motion not in scenario.motions:
            raise ValueError(f"{spec!r}: no motion {motion!r} (motions: {', '.join(scenario.motions)})")
        return Constant(
            ("D_act", motion),
            _start(low, high, start, scenario.motions[motion].D_act),
            low,
            high,
            name=head.replace(".", "_"),
        )
    raise ValueError(f"{spec!r}: a constant is k[.R1,R2,...] or D_act.MOTION, got {head!r}")


def parse_limit(spec: str):
    """A :class:`adrswarm.design.optimal_control.Limit` from ``OBJECTIVE<=BOUND`` or ``>=``."""
    from adrswarm.design.optimal_control import Limit

    for op in ("<=", ">="):
        if op in spec:
            name, _, bound = spec.partition(op)
            try:
                value = float(bound)
            except ValueError:
                raise ValueError(f"{spec!r}: the bound after {op} must be a number, got {bound!r}") from None
            return Limit(name.strip(), upper=value) if op == "<=" else Limit(name.strip(), lower=value)
    raise ValueError(f"{spec!r}: write OBJECTIVE<=BOUND or OBJECTIVE>=BOUND, e.g. eta_waste@6.2<=0.3")
