r"""Fig. 5: run time per iteration of the micro model over that of the macro model, against N.

``tau`` is the time per iteration averaged over the 200 steps of t in [1.6, 2.0] s (Par 1,
dt = 0.002 s), measured as the difference of two otherwise identical runs that end at 2.0 s and
at 1.6 s (setup, placement and output cancel), each the minimum of a few repeats. Timings run
one at a time in this process after every other simulation has finished, on one numba thread,
and count the process's CPU time: the machine is shared, and CPU time of a one-thread run is
what other processes' load does not inflate (wall time would measure the load).

The second curve uses the macro model at its best accurate step: every (integrator, dt) candidate
of the plan is run to t = 6.2 s and compared with a fine reference; the one with the largest dt
whose masses of P1, P2 and W are within ``plan.step_tolerance`` of the reference is timed over the
whole flight, and its cost per 0.002 s of simulated time is the tau of the ratio.
"""

from __future__ import annotations

import os
import time

import numpy as np
from matplotlib.figure import Figure

from adrswarm.compare import compare
from adrswarm.metrics import species_mass
from adrswarm.reproduce.common import Check, Context, Section, Table, crossing, number, sci
from adrswarm.reproduce.plan import population
from adrswarm.reproduce.runs import PAPER_MACRO, Run, run_spec

__all__ = ["runs", "step_runs", "measure_and_analyse", "WINDOW", "PAPER_TAU_MACRO"]

#: The paper's timing window [s] and its macro time per iteration [s] (2.53 GHz laptop).
WINDOW = (1.6, 2.0)
PAPER_TAU_MACRO = 1.42
DT = 0.002
T_FLIGHT = 6.2


def _step_options(integrator: str, dt: float | None) -> dict:
    return {"method": "sph", "integrator": integrator, **({} if dt is None else {"dt": dt})}


def step_runs(plan) -> dict[tuple[str, float | None], Run]:
    """Macro runs of Par 1 for every step candidate, the paper's Euler step and the reference."""
    cands = [("euler", None), *plan.macro_steps, plan.macro_reference]
    return {c: run_spec("macro", params="par1", options=_step_options(*c)) for c in cands}


def runs(plan) -> list[Run]:
    return list(step_runs(plan).values())


def _timed(ctx: Context, model: str, n_robots: int, t_end: float, repeats: int, options: dict | None = None) -> float:
    """Minimum CPU time [s] of ``repeats`` runs of Par 1 to ``t_end`` with one output.

    Flowers scale with N (:func:`adrswarm.reproduce.plan.population`), so every N runs at the
    paper's concentrations: with 1e4 flowers per plant and few robots, the element mass 6/N makes
    one encounter's probability exceed 1 (at N = 1000 already), which the micro model refuses."""
    from adrswarm.scenarios import pollination
    from adrswarm.simulate import simulate

    if model in ctx.stand_in:
        model, options = ctx.stand_in[model], None
    sc = pollination("par1", **population(n_robots), t_end=t_end, output_times=[t_end])
    best = np.inf
    for i in range(repeats):
        start = time.process_time()
        simulate(sc, model=model, seed=i, **(options or {}))
        best = min(best, time.process_time() - start)
    return float(best)


def _tau(ctx: Context, model: str, n_robots: int, repeats: int) -> float:
    """CPU time per iteration [s] over the window (difference of two runs); the macro model
    runs the paper's scheme."""
    steps = round((WINDOW[1] - WINDOW[0]) / DT)
    options = PAPER_MACRO if model == "macro" else None
    long = _timed(ctx, model, n_robots, WINDOW[1], repeats, options)
    short = _timed(ctx, model, n_robots, WINDOW[0], repeats, options)
    return max(long - short, 0.0) / steps


def _best_step(ctx: Context) -> tuple[Table, tuple | None, list[str]]:
    plan = ctx.plan
    sruns = step_runs(plan)
    ref_run = sruns[plan.macro_reference]
    notes = []
    if ref_run.key not in ctx.paths:
        return Table("step study", ["note"], [["reference run failed"]]), None, ["The reference run failed."]
    ref = ctx.get(ref_run)
    rows, accurate = [], []
    for cand, r in sruns.items():
        if cand == plan.macro_reference:
            continue
        name = f"{cand[0]}, dt = {DT if cand[1] is None else cand[1]:g} s"
        if r.key not in ctx.paths:
            rows.append([name, "refused", "", "", ""])
            notes.append(f"{name}: {ctx.failures.get(r.key, 'failed')}")
            continue
        ds = ctx.get(r)
        errs = []
        for s in ("P1", "P2", "W"):
            a, b = species_mass(ds, s, T_FLIGHT), species_mass(ref, s, T_FLIGHT)
            errs.append(abs(a - b) / abs(b))
        cmp = compare(ds, ref).sel(time=T_FLIGHT, method="nearest")
        e = max(float(cmp["eps"].sel(species=s)) for s in ("P1", "P2"))
        ok = max(errs) <= plan.step_tolerance
        rows.append([name, number(max(errs)), e, "yes" if ok else "no", float(ds.attrs.get("wall_time_s", np.nan))])
        if ok and cand[1] is not None:
            accurate.append(cand)
    best = max(accurate, key=lambda c: (c[1], -["euler", "rk2", "rk4"].index(c[0]))) if accurate else None
    table = Table(
        caption=f"Macro step study (Par 1, t = {T_FLIGHT} s) against {plan.macro_reference[0]} at dt = "
        f"{plan.macro_reference[1]:g} s; accurate = masses of P1, P2, W within {plan.step_tolerance:.0%}. "
        "Wall times here ran two at a time in the pool, for orientation only.",
        columns=["scheme", "max rel. mass error", "max eps P1/P2 [mass/ft^2]", "accurate", "wall [s] (pool)"],
        rows=rows,
    )
    return table, best, notes


def measure_and_analyse(ctx: Context) -> Section:
    plan = ctx.plan
    sec = Section(
        "fig5",
        "Fig. 5: cost of the micro model over the macro model",
        intro=(
            "tau = time per iteration over the 200 steps of t in [1.6, 2.0] s (Par 1, dt = 0.002 s), "
            "measured on this machine as the difference of runs ending at 2.0 s and at 1.6 s "
            f"(minimum of {plan.timing_repeats} or more repeats), in CPU seconds of one numba thread "
            f"(the machine's {os.cpu_count()} cores are shared with other work, which would inflate wall "
            "times). Both models at the paper's concentrations (flowers per plant = N)."
        ),
    )
    from adrswarm._jit import get_threads, set_threads

    threads = get_threads()
    set_threads(1)
    try:
        # warm the JIT caches so compilation is not timed
        _timed(ctx, "micro", 2_000, 0.02, 1)
        _timed(ctx, "macro", 2_000, 0.02, 1, PAPER_MACRO)
        tau_macro = _tau(ctx, "macro", plan.n_robots, max(plan.timing_repeats, 3))
        ns, tau_micro = [], []
        for n in plan.timing_n:
            repeats = plan.timing_repeats + (2 if n < 10_000 else 0)
            ns.append(n)
            tau_micro.append(_tau(ctx, "micro", n, repeats))
        ns, tau_micro = np.array(ns, float), np.array(tau_micro)
        step_table, best, notes = _best_step(ctx)
        sec.notes.extend(notes)
        tau_best = None
        if best is not None:
            flight = _timed(ctx, "macro", plan.n_robots, T_FLIGHT, 2, _step_options(*best))
            paper_flight = _timed(ctx, "macro", plan.n_robots, T_FLIGHT, 1, _step_options("euler", None))
            tau_best = flight * DT / T_FLIGHT
    finally:
        set_threads(threads)
    if best is not None:
        sec.tables.append(
            Table(
                caption="Macro model over the whole 6.2 s flight, timed alone (one thread, CPU time)",
                columns=["scheme", "CPU [s]", "per 0.002 s of flight [s]"],
                rows=[
                    ["euler, dt = 0.002 s (paper)", paper_flight, paper_flight * DT / T_FLIGHT],
                    [f"{best[0]}, dt = {best[1]:g} s (best accurate)", flight, tau_best],
                ],
            )
        )
    rows = []
    for n, tm in zip(ns, tau_micro):
        row = [int(n), tm, tm / tau_macro if tau_macro > 0 else "timer resolution"]
        row.append(tm / tau_best if tau_best else "no accurate step")
        rows.append(row)
    sec.tables.insert(
        0,
        Table(
            caption=f"tau per iteration [s]; tau_macro (paper's scheme) = {tau_macro:.3g} s here, "
            f"{PAPER_TAU_MACRO} s in the paper (2.53 GHz laptop)",
            columns=["N", "tau_micro [s]", "tau_micro / tau_macro", "tau_micro / tau_macro(best step)"],
            rows=rows,
        ),
    )
    sec.tables.append(step_table)
    ratio = tau_micro / tau_macro if tau_macro > 0 else np.full_like(tau_micro, np.nan)
    cross = _crossover(ns, ratio)
    cross_best = _crossover(ns, tau_micro / tau_best) if tau_best else None
    fig = Figure(figsize=(6.5, 4.5), layout="constrained")
    ax = fig.subplots()
    ax.loglog(ns, ratio, "o-", label="macro: paper's Euler, dt = 0.002 s")
    if tau_best:
        ax.loglog(ns, tau_micro / tau_best, "s--", label=f"macro: {best[0]}, dt = {best[1]:g} s (best accurate)")
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlabel("robots N")
    ax.set_ylabel("tau_micro / tau_macro")
    ax.set_title("Par 1, per-iteration cost over t in [1.6, 2.0] s")
    ax.legend(fontsize=8)
    sec.figures.append((ctx.save(fig, "fig5_cost_ratio.png"), "tau_micro / tau_macro against N (Par 1)."))
    sec.checks.append(
        Check(
            claim="the micro model becomes slower than the macro model as N grows",
            paper="crossover at N of about 3000 (tau_macro = 1.42 s per iteration, MATLAB-era laptop)",
            measured=f"crossover N = {sci(cross)} (paper's scheme), {sci(cross_best)} (best accurate step); "
            f"tau_macro = {tau_macro:.3g} s",
            matched=None,
            why="The crossover depends on the two implementations' speeds, not on the models: here both are "
            "compiled (numba), so the absolute times and the crossover N are this machine's, not the paper's. "
            "The shape (ratio growing linearly in N, macro cost independent of N) is the claim that transfers.",
        )
    )
    big = (ns >= 1000) & (tau_micro > 0)  # a run below the clock's resolution has no logarithm
    p = np.polyfit(np.log(ns[big]), np.log(tau_micro[big]), 1)[0] if np.sum(big) > 1 else np.nan
    sec.notes.append(f"tau_micro grows as N^{p:.2f} for N >= 1000 (linear cost would be N^1).")
    return sec


def _crossover(ns: np.ndarray, ratio: np.ndarray) -> float | None:
    """N where the ratio crosses 1 (log-log interpolation); None outside the measured range."""
    good = np.isfinite(ratio) & (ratio > 0)
    x, y = np.log(ns[good]), np.log(ratio[good])
    c = crossing(x, -y, 0.0)
    return None if c is None else float(np.exp(c))
