r"""Optimal-control design: whole fields optimised by gradients of the macro model.

:func:`optimize_controls` (also ``optimize(..., method="gradient")`` and ``adrswarm optimize
--method gradient``) minimises, in the unit cube of the controls' bounds (``u = (p - lo) / (hi -
lo)``),

    L(u) = s f(p(u)) / |f(p0)| + w_x sum (u_i - u_j)^2 + w_t sum (u_i - u_j)^2,

``s = -1`` for a maximised objective, the sums over neighbouring control cells along each space
axis and along time (the smoothness penalty, weights ``smoothness = (w_x, w_t)``), with scipy's
L-BFGS-B (bounds only), SLSQP or trust-constr (bounds and constraints ``g(p) <= bound`` or
``>=``). Values and gradients come from :class:`adrswarm.adjoint.gradient.Gradient` (one
forward and one reverse pass per evaluation). The robot limits enter as bounds
(:func:`flight_speed_limit`: ``max|v| + 2 sigma / dt <= max_speed``; :func:`rate_limit`:
``c_d dt <= 1``); crowding and every other rule of :func:`adrswarm.policy.from_scenario` are
checked on the final design, whose exported policy is in the result.

Resumable: with ``checkpoint=PATH`` every evaluation (the iterate, values and gradients, as exact
hexadecimal floats) is written atomically; ``resume=True`` replays the optimiser from the start
and serves each evaluation from the file while the requested iterate equals the stored one
bit for bit, under a key of the whole problem (scenario, controls, objectives, options) that must
match before any entry is trusted. The optimiser is deterministic, so a resumed run ends where
an uninterrupted one does.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from adrswarm.adjoint.controls import Constant, ControlField, Controls, apply_controls
from adrswarm.progress import progress_bar

__all__ = ["optimize_controls", "SOLVERS", "flight_speed_limit", "rate_limit", "Limit", "design_scenario"]

log = logging.getLogger(__name__)

SOLVERS = ("L-BFGS-B", "SLSQP", "trust-constr")


@dataclass(frozen=True)
class Limit:
    """A constraint on a further objective: ``objective <= upper`` and/or ``>= lower``."""

    objective: object
    upper: float | None = None
    lower: float | None = None


class _Budget(Exception):
    pass


def flight_speed_limit(scenario, motion: str, max_speed: float | None = None) -> float:
    """The largest drift speed a motion may be given, ``max_speed - 2 sigma / dt`` with ``sigma =
    sqrt(2 D dt)`` at the motion's D and the scenario's dt [length/time] (docs/model.md 5.3);
    ``max_speed`` defaults to the scenario's ``max_flight_speed`` metadata."""
    if max_speed is None:
        from adrswarm.policy import RobotConstraints

        max_speed = RobotConstraints.from_metadata(scenario.metadata).max_flight_speed
        if max_speed is None:
            raise ValueError("give max_speed: the scenario states no max_flight_speed")
    dt = scenario.time.dt
    limit = max_speed - 2.0 * math.sqrt(2.0 * scenario.motions[motion].D * dt) / dt
    if limit <= 0:
        raise ValueError(f"motion {motion}: its noise alone reaches the top speed {max_speed:g}; lower D_act")
    return limit


def rate_limit(scenario, reaction: int, r_e: float | None = None) -> float:
    """The largest k of a robot-flower reaction with ``c_d dt = k m dt / V_e <= 1``, ``V_e`` the
    ball of the sensing radius ``r_e`` (default: ``options.micro.r_e`` or the robot's own
    ``sigma``) [the units of k] (docs/model.md 2.4)."""
    from adrswarm.numerics import ball_volume

    rx = scenario.network
    a = int(rx.reactants[reaction, 0])
    motion = scenario.motion_of(scenario.species_names[a])
    dt = scenario.time.dt
    r = r_e or scenario.options.micro.r_e or math.sqrt(2.0 * motion.D * dt)
    return ball_volume(r, scenario.dim) / (scenario.mass * dt)


def _penalty(controls: Controls, u: np.ndarray, smoothness) -> tuple[float, np.ndarray]:
    """Smoothness penalty of the unit-scaled vector ``u`` and its gradient."""
    w_space, w_time = smoothness
    total, grad = 0.0, np.zeros_like(u)
    for c, s in zip(controls.items, controls.slices()):
        if not isinstance(c, ControlField):
            continue
        v = u[s].reshape(c.values.shape)
        g = np.zeros_like(v)
        for ax, name in enumerate(c.axes):
            w = w_time if name == "t" else w_space
            if w == 0 or v.shape[ax] < 2:
                continue
            diff = np.diff(v, axis=ax)
            total += w * float(np.sum(diff**2))
            lo = [slice(None)] * v.ndim
            hi = [slice(None)] * v.ndim
            lo[ax], hi[ax] = slice(0, -1), slice(1, None)
            g[tuple(lo)] -= 2 * w * diff
            g[tuple(hi)] += 2 * w * diff
        grad[s] = g.ravel()
    return total, grad


def _hex(a) -> list[str]:
    return [float(x).hex() for x in np.ravel(a)]


def _unhex(a, shape=None) -> np.ndarray:
    out = np.array([float.fromhex(x) for x in a])
    return out if shape is None else out.reshape(shape)


def _problem_key(scenario, controls, names, limits, solver, smoothness, fv, tol) -> str:
    h = hashlib.sha256()
    h.update(scenario.hash.encode())
    for c in controls.items:
        h.update(repr((type(c).__name__, c.label, c.target)).encode())
        if isinstance(c, ControlField):
            h.update(repr((c.axes, c.interpolation)).encode())
            for co in c.coords:
                h.update(np.ascontiguousarray(co).tobytes())
        lo, hi = c.bounds()
        h.update(np.ascontiguousarray(c.values).tobytes() + lo.tobytes() + hi.tobytes())
    h.update(
        json.dumps(
            [names, [(l.upper, l.lower) for l in limits], solver, list(smoothness), fv, tol],
            sort_keys=True,
            default=str,
        ).encode()
    )
    return h.hexdigest()


class _Checkpoint:
    """The evaluations of one problem, on disk (see the module docstring)."""

    def __init__(self, path, key, resume: bool):
        self.path, self.key = (Path(path) if path else None), key
        self.stored: list = []
        self.new: list = []
        if self.path is not None and resume and self.path.exists():
            try:
                data = json.loads(self.path.read_text())
                if data.get("key") != key:
                    log.warning("checkpoint %s is of another problem: not used", self.path)
                else:
                    self.stored = data["evaluations"]
            except (OSError, ValueError, KeyError, TypeError) as exc:
                log.warning("checkpoint %s is unreadable (%s): not used", self.path, exc)
        self.replaying = bool(self.stored)

    def lookup(self, u: np.ndarray):
        """The stored evaluation at ``u`` if the replay has reached it, else None (replay ends)."""
        i = len(self.new)
        if not self.replaying or i >= len(self.stored):
            self.replaying = False
            return None
        entry = self.stored[i]
        if entry["u"] != _hex(u):
            log.warning("checkpoint %s diverges at evaluation %d: recomputing from there", self.path, i)
            self.replaying = False
            return None
        return entry

    def add(self, entry) -> None:
        self.new.append(entry)
        if self.path is not None:
            from adrswarm.atomic import write_text

            write_text(self.path, json.dumps({"key": self.key, "evaluations": self.new}))


def optimize_controls(
    scenario,
    controls: Controls | Sequence,
    objective,
    *,
    limits: Sequence[Limit] = (),
    solver: str = "L-BFGS-B",
    budget: int = 40,
    tol: float = 1e-9,
    smoothness: tuple[float, float] = (0.0, 0.0),
    fv: dict | None = None,
    checkpoint=None,
    resume: bool = False,
    progress: bool = False,
    check_policy: bool = True,
) -> xr.Dataset:
    r"""Optimise ``controls`` for ``objective`` (see the module docstring).

    controls : :class:`~adrswarm.adjoint.controls.Controls` (or a list of fields and constants);
        their values are the start, their bounds the box.
    objective : as :class:`~adrswarm.adjoint.gradient.Gradient` (text such as ``"ratio@6.2"``).
    limits : :class:`Limit` s (SLSQP and trust-constr only).
    budget : most value-and-gradient evaluations; tol : the solver's tolerance.
    smoothness : (w_x, w_t) weights of the penalty; fv : options of the differentiated model
        (default refine 2); checkpoint, resume : see the module docstring.

    Returns a Dataset over ``evaluation`` (objective, each limit, penalty, loss, gradient norm,
    wall time, whether it came from the checkpoint) with the best design's control values as
    variables ``design_<label>``; attrs ``design`` (the designed scenario as TOML: its tables run
    in every model), ``policy`` (its exported policy as JSON, or ``policy_problems``), ``best``.
    """
    from adrswarm.adjoint.gradient import Gradient, as_gradient_objective

    controls = controls if isinstance(controls, Controls) else Controls(tuple(controls))
    problems = []
    if solver not in SOLVERS:
        problems.append(f"solver must be one of {', '.join(SOLVERS)}, got {solver!r}")
    if limits and solver == "L-BFGS-B":
        problems.append("limits (constraints on further objectives) need solver='SLSQP' or 'trust-constr'")
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget < 1:
        problems.append(f"budget must be an integer >= 1, got {budget!r}")
    if not (isinstance(tol, (int, float)) and 0 < tol < 1):
        problems.append(f"tol must lie in (0, 1), got {tol!r}")
    if len(smoothness) != 2 or any(not (isinstance(w, (int, float)) and w >= 0) for w in smoothness):
        problems.append(f"smoothness must be two weights >= 0 (space, time), got {smoothness!r}")
    if controls.size == 0:
        problems.append("give at least one control")
    for lim in limits:
        if lim.upper is None and lim.lower is None:
            problems.append(f"limit on {lim.objective}: give upper or lower")
    if resume and checkpoint is None:
        problems.append("resume needs a checkpoint path")
    if problems:
        raise ValueError("; ".join(problems))
    fv = dict(fv) if fv is not None else {"refine": 2}
    main = as_gradient_objective(objective, scenario)
    limit_objs = [as_gradient_objective(lim.objective, scenario) for lim in limits]
    grad = Gradient(scenario, controls, [main] + limit_objs, fv=fv)
    lo, hi = controls.bounds()
    span = hi - lo
    if np.any(span <= 0):
        raise ValueError("every control needs lower < upper (a fixed value is not a control)")
    u0 = (controls.vector() - lo) / span
    names = [main.name] + [o.name for o in limit_objs]
    key = _problem_key(scenario, controls, names, limits, solver, smoothness, fv, tol)
    store = _Checkpoint(checkpoint, key, resume)
    history: list[dict] = []
    state = {"scale": None, "last": None, "bar": None}

    def evaluate(u):
        u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
        if state["last"] is not None and np.array_equal(state["last"][0], u):
            return state["last"][1]
        if len(history) >= budget:
            raise _Budget
        entry = store.lookup(u)
        start = _time.perf_counter()
        if entry is not None:
            values, jac = _unhex(entry["values"]), _unhex(entry["jac"], (len(names), controls.size))
            cached = True
        else:
            values, jac = grad.values_and_jacobian(lo + span * u)
            cached = False
            entry = {"u": _hex(u), "values": _hex(values), "jac": _hex(jac)}
        store.add(entry)
        if state["scale"] is None:
            state["scale"] = abs(float(values[0])) or 1.0
        scale = state["scale"]
        pen, pen_grad = _penalty(controls, u, smoothness)
        sign = -1.0 if main.sense == "max" else 1.0
        loss = sign * values[0] / scale + pen
        g = sign * jac[0] * span / scale + pen_grad
        out = (loss, g, values, jac * span)
        state["last"] = (u.copy(), out)
        feasible = all(
            (lim.upper is None or values[i + 1] <= lim.upper * (1 + 1e-9))
            and (lim.lower is None or values[i + 1] >= lim.lower * (1 - 1e-9))
            for i, lim in enumerate(limits)
        )
        history.append(
            {
                "u": u.copy(),
                "values": values.copy(),
                "penalty": pen,
                "loss": float(loss),
                "grad_norm": float(np.linalg.norm(g)),
                "wall": _time.perf_counter() - start,
                "cached": cached,
                "feasible": feasible,
            }
        )
        if state["bar"] is not None:
            state["bar"].update(1)
            state["bar"].set_postfix_str(f"{main.name} = {values[0]:.6g}")
        return out

    from scipy.optimize import NonlinearConstraint, minimize

    # Constraints in units of their bound (|b|, or 1 when b = 0), as the objective is in units of
    # its start: an eta_waste of 0.3 and a gradient of order 1 weigh alike in the solver's QP.
    cons = []
    for i, lim in enumerate(limits):
        row = i + 1
        upper = math.inf if lim.upper is None else lim.upper
        lower = -math.inf if lim.lower is None else lim.lower
        if solver == "SLSQP":
            for b, sign in ((lim.upper, -1.0), (lim.lower, 1.0)):
                if b is None:
                    continue
                unit = abs(b) or 1.0
                cons.append(
                    {
                        "type": "ineq",
                        "fun": lambda u, r=row, b=b, s=sign, w=unit: s * (evaluate(u)[2][r] - b) / w,
                        "jac": lambda u, r=row, s=sign, w=unit: s * evaluate(u)[3][r] / w,
                    }
                )
        else:
            unit = max(abs(b) for b in (lim.upper, lim.lower) if b is not None) or 1.0
            cons.append(
                NonlinearConstraint(
                    lambda u, r=row, w=unit: evaluate(u)[2][r] / w,
                    lower / unit,
                    upper / unit,
                    jac=lambda u, r=row, w=unit: evaluate(u)[3][r][None, :] / w,
                )
            )
    options = {
        "L-BFGS-B": {"maxfun": budget, "maxiter": budget, "ftol": tol, "gtol": tol},
        "SLSQP": {"maxiter": budget, "ftol": tol},
        "trust-constr": {"maxiter": budget, "gtol": tol, "xtol": tol},
    }[solver]
    start = _time.perf_counter()
    with progress_bar(progress, budget, f"optimize (gradient, {solver})", unit="eval") as bar:
        state["bar"] = bar
        try:
            res = minimize(
                lambda u: evaluate(u)[0],
                u0,
                jac=lambda u: evaluate(u)[1],
                method=solver,
                bounds=[(0.0, 1.0)] * controls.size,
                constraints=cons,
                options=options,
            )
            message = str(res.message)
        except _Budget:
            message = f"stopped: budget of {budget} evaluations reached"
    wall = _time.perf_counter() - start
    return _dataset(
        scenario, controls, grad, history, names, limits, lo, span, solver, message, wall, fv, smoothness, check_policy
    )


def design_scenario(ds: xr.Dataset):
    """The designed scenario of an optimal-control Dataset (its tables run in every model)."""
    import tomllib

    from adrswarm.scenario import Scenario

    return Scenario.from_dict(tomllib.loads(ds.attrs["design"]))


def _dataset(
    scenario, controls, grad, history, names, limits, lo, span, solver, message, wall, fv, smoothness, check_policy
):
    feasible = np.array([h["feasible"] for h in history], dtype=bool)
    loss = np.array([h["loss"] for h in history])
    best = int(np.argmin(np.where(feasible, loss, np.inf))) if feasible.any() else int(np.argmin(loss))
    best_controls = controls.with_vector(lo + span * history[best]["u"])
    data = {
        "objective": ("evaluation", np.array([h["values"][0] for h in history]), {"long_name": names[0]}),
        "penalty": ("evaluation", np.array([h["penalty"] for h in history])),
        "loss": ("evaluation", loss),
        "grad_norm": ("evaluation", np.array([h["grad_norm"] for h in history])),
        "wall_time": ("evaluation", np.array([h["wall"] for h in history]), {"units": "s"}),
        "from_checkpoint": ("evaluation", np.array([h["cached"] for h in history], dtype=bool)),
        "feasible": ("evaluation", feasible),
    }
    for i, name in enumerate(names[1:]):
        data[f"limit_{i}"] = ("evaluation", np.array([h["values"][i + 1] for h in history]), {"long_name": name})
    coords = {"evaluation": np.arange(len(history))}
    for c in best_controls.items:
        label = c.label
        if isinstance(c, Constant):
            data[f"design_{label}"] = ((), c.value)
            continue
        dims = [f"{label}_{a}" for a in c.axes]
        for d, co in zip(dims, c.coords):
            coords[d] = co[:-1] if c.interpolation == "constant" else co
        data[f"design_{label}"] = (dims, c.values, {"interpolation": c.interpolation, "target": repr(c.target)})
        data[f"initial_{label}"] = (dims, next(o for o in controls.items if o.label == label).values)
    ds = xr.Dataset(data, coords=coords)
    designed = apply_controls(scenario, best_controls)
    ds.attrs.update(
        {
            "kind": "optimal_control",
            "method": "gradient",
            "solver": solver,
            "message": message,
            "objective": names[0],
            "sense": grad.objectives[0].sense,
            "limits": json.dumps(
                [{"objective": n, "upper": lim.upper, "lower": lim.lower} for n, lim in zip(names[1:], limits)]
            ),
            "model": f"macro, flux scheme (adrswarm.adjoint.flux), gradient by the {grad.engine} engine",
            "fv": json.dumps(fv, sort_keys=True),
            "smoothness": list(smoothness),
            "n_controls": controls.size,
            "n_evaluations": len(history),
            "wall_time_s": wall,
            "best": json.dumps(
                {
                    "evaluation": best,
                    names[0]: float(history[best]["values"][0]),
                    **{n: float(history[best]["values"][i + 1]) for i, n in enumerate(names[1:])},
                }
            ),
            "design": designed.to_toml(),
        }
    )
    if check_policy:
        from adrswarm.policy import PolicyError, from_scenario

        try:
            ds.attrs["policy"] = from_scenario(designed).model_dump_json()
        except PolicyError as exc:
            ds.attrs["policy_problems"] = "; ".join(exc.problems)
    return ds
