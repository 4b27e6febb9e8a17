r"""Optimal-control design on the orchard (issue 22 item 4, docs/optimal-control.md).

Par 1, 1e4 robots, t_end = 6.2 s. The controls: the flight velocity v_x on 8 x 3 cells of the
orchard in 4 intervals of the flight (96 values, bounds [V_MIN, v_max] with v_max the flight
speed left by Par 1's noise, 8.2 ft/s) and one k per row (4 values, [K_MIN, K_MAX]): 100 controls.

1. Cost: one forward run of the differentiated model (JAX flux scheme) against value and whole
   gradient, best of a few in the same run; also against the numba flux scheme's run at the
   same resolution and the default macro run (co-moving, refine 8).
2. Designs, each from Par 1: the ratio eta_poll / eta_waste by L-BFGS-B; eta_poll with eta_waste
   <= Par 1's eta_waste by SLSQP. CMA-ES over the paper's constants (k, v, with D tied to the
   top speed as in Table I) and CMA-ES over the same 100 controls, each with the gradient
   ratio design's cost in forward-run equivalents.
3. Every design verified on the default macro model and by a micro ensemble (95 % intervals).

    python benchmarks/optimal_control.py                 # the default run: a few minutes
    python benchmarks/optimal_control.py --budget 40 --members 8 --figure docs/figures/optimal_control.png
    python benchmarks/optimal_control.py --members 16 --verify benchmarks/results/optimal_control/*.toml
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import numpy as np

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from adrswarm import simulate  # noqa: E402
from adrswarm.adjoint import Constant, ControlField, Controls  # noqa: E402
from adrswarm.adjoint.controls import apply_controls  # noqa: E402
from adrswarm.adjoint.gradient import Gradient  # noqa: E402
from adrswarm.design import objectives as O  # noqa: E402
from adrswarm.design.ensemble import ensemble  # noqa: E402
from adrswarm.design.optimal_control import Limit, design_scenario, flight_speed_limit, optimize_controls  # noqa: E402
from adrswarm.design.sweep import var_name  # noqa: E402
from adrswarm.metrics import eta_poll, eta_waste  # noqa: E402
from adrswarm.scenarios import pollination  # noqa: E402
from adrswarm.scenarios.pollination import constrained_D  # noqa: E402

V_MIN, K_MIN, K_MAX = 1.0, 0.5, 60.0
ROW_EDGES = np.array([0.0, 13.0, 25.0, 37.0, 50.0])  # one k per row (rows at x = 7, 19, 31, 43)


def field_controls(scenario, v0, k0):
    t_end = scenario.time.t_end
    vmax = flight_speed_limit(scenario, "flight")
    vx = ControlField(
        ("velocity", "flight", 0),
        ("x", "y", "t"),
        (np.linspace(0, 50, 9), np.linspace(0, 18, 4), np.linspace(0, t_end, 5)),
        np.full((8, 3, 4), min(v0, vmax)),
        lower=V_MIN,
        upper=vmax,
        name="vx",
    )
    k = ControlField(
        ("rate", tuple(range(16))), ("x",), (ROW_EDGES,), np.full(4, k0), lower=K_MIN, upper=K_MAX, name="k"
    )
    return Controls((vx, k))


def first_order(g, controls, ds, name):
    """Print the first-order optimality of a design: the gradient of the objective in the unit
    cube at the best iterate, its part that is not blocked by an active bound (the projected
    gradient: zero at a bound-constrained stationary point), and the active bounds."""
    best = json.loads(ds.attrs["best"])["evaluation"]
    lo, hi = controls.bounds()
    span = hi - lo
    u = np.clip((_design_vector(controls, ds) - lo) / span, 0.0, 1.0)
    _, grad = g.value_and_grad(lo + span * u)
    gu = grad * span  # d ratio / d u (maximised)
    blocked = ((u >= 1 - 1e-9) & (gu > 0)) | ((u <= 1e-9) & (gu < 0))
    proj = np.where(blocked, 0.0, gu)
    print(
        f"first order, {name} (evaluation {best}): |grad| {np.linalg.norm(gu):.3g}, "
        f"projected {np.linalg.norm(proj):.3g}; "
        f"{int((u >= 1 - 1e-9).sum())} controls at the upper bound, {int((u <= 1e-9).sum())} at the lower, of {u.size}",
        flush=True,
    )


def _design_vector(controls, ds):
    return np.concatenate([np.ravel(ds[f"design_{c.label}"].values) for c in controls.items])


def best_of(f, n=3):
    out = math.inf
    for _ in range(n):
        t = time.perf_counter()
        f()
        out = min(out, time.perf_counter() - t)
    return out


def metrics_of(masses, species):
    m = {s: masses[-1, species.index(s)] for s in species}
    m0 = m["U1"] + m["U2"] + m["P1"] + m["P2"]
    return (m["P1"] + m["P2"]) / m0, m["W"] / m0


def cma_search(model, to_vector, x0, lo, hi, budget, seed, target=None):
    """CMA-ES (the cma package) on the forward model, maximising the ratio; returns the best
    point, its ratio and the evaluation at which ``target`` was first reached (or None)."""
    import cma

    species = list(model.species)
    lo, hi = np.asarray(lo), np.asarray(hi)
    es = cma.CMAEvolutionStrategy(
        list((np.asarray(x0) - lo) / (hi - lo)),
        0.3,
        {"bounds": [0, 1], "maxfevals": budget, "seed": seed + 1, "verbose": -9},
    )
    best, best_x, n, reached = -math.inf, None, 0, None
    while not es.stop() and n < budget:
        X = es.ask()
        f = []
        for u in X:
            x = lo + (hi - lo) * np.asarray(u)
            poll, waste = metrics_of(model.masses(to_vector(x)), species)
            r = poll / waste if waste > 0 else 0.0
            n += 1
            if r > best:
                best, best_x = r, x
            if target is not None and reached is None and r >= target:
                reached = n
            f.append(-r)
        es.tell(X, f)
    return best_x, best, reached, n


def verify(scenario, members, seed):
    """Default macro model and a micro ensemble: (ratio, eta_poll, eta_waste) and the intervals;
    no ensemble when ``members`` is 0."""
    macro = simulate(scenario, "macro")
    out = {
        "macro": (
            float(eta_poll(macro, 6.2) / eta_waste(macro, 6.2)),
            float(eta_poll(macro, 6.2)),
            float(eta_waste(macro, 6.2)),
        )
    }
    if members == 0:
        out["micro"] = None
        return out
    objs = [O.ratio(6.2), O.eta_poll(6.2), O.eta_waste(6.2)]
    ens = ensemble(scenario, objs, n=members, seed=seed, workers=1)
    keys = [var_name(o.name) for o in objs]
    out["micro"] = [(float(ens[f"{k}_mean"]), float(ens[f"{k}_low"]), float(ens[f"{k}_high"])) for k in keys]
    return out


def figure(ds, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    v = ds["design_vx"].values  # [8, 3, 4]
    t = ds["vx_t"].values
    fig, axes = plt.subplots(1, 5, figsize=(15, 2.8), gridspec_kw={"width_ratios": [1, 1, 1, 1, 0.9]})
    for j in range(4):
        ax = axes[j]
        im = ax.imshow(
            v[:, :, j].T, origin="lower", extent=(0, 50, 0, 18), vmin=V_MIN, vmax=v.max(), cmap="viridis", aspect="auto"
        )
        for x in (7, 19, 31, 43):
            for y in (3, 9, 15):
                ax.add_patch(plt.Rectangle((x - 2, y - 2), 4, 4, fill=False, ec="w", lw=0.6))
        end = t[j + 1] if j + 1 < len(t) else 6.2
        ax.set_title(f"v_x, t in [{t[j]:.2f}, {end:.2f}) s", fontsize=9)
        ax.set_xlabel("x [ft]")
        if j == 0:
            ax.set_ylabel("y [ft]")
    fig.colorbar(im, ax=axes[:4], label="v_x [ft/s]", fraction=0.02)
    k = ds["design_k"].values
    axes[4].bar(np.arange(4), k, color="C1")
    axes[4].axhline(10.0, color="k", lw=0.8, ls="--", label="Par 1")
    axes[4].set_xticks(range(4), ["row 1", "row 2", "row 3", "row 4"], fontsize=8)
    axes[4].set_ylabel("k")
    axes[4].legend(fontsize=8)
    axes[4].set_title("k per row", fontsize=9)
    fig.savefig(path, dpi=120, bbox_inches="tight")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--refine", type=int, default=1, help="FV cells per output cell of the differentiated model")
    ap.add_argument("--budget", type=int, default=25, help="value-and-gradient evaluations per gradient design")
    ap.add_argument("--members", type=int, default=4, help="micro runs per verified design")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cost-only", action="store_true", help="print the cost line and stop")
    ap.add_argument("--figure", default=None, help="write the designed fields (PNG) here")
    ap.add_argument("--json", default=None, help="write the table's numbers (JSON) here")
    ap.add_argument(
        "--jax", action="store_true", help="also time the JAX engine (reverse-mode AD; compiles for minutes)"
    )
    ap.add_argument("--save", default=None, help="write every design's scenario (TOML) into this directory")
    ap.add_argument(
        "--verify",
        nargs="+",
        default=None,
        metavar="TOML",
        help="only verify these saved designs (default macro model and --members micro runs) and stop",
    )
    ap.add_argument(
        "--micro",
        default=None,
        help="comma-separated rows of the table to verify by micro ensembles (0 Par 1, 1 ratio, 2 eta_poll "
        "under the waste bound, 3 constant, 4 CMA-ES constants, 5 CMA-ES 100 controls); default every row",
    )
    a = ap.parse_args(argv)
    if a.verify:
        from adrswarm import load_scenario

        for path in a.verify:
            t0 = time.process_time()
            res = verify(load_scenario(path), a.members, a.seed)
            print(json.dumps({"design": path, "members": a.members, "seed": a.seed, **res}), flush=True)
            print(f"  ({time.process_time() - t0:.0f} CPU s)", flush=True)
        return
    fv = {"refine": a.refine}
    s = pollination("par1", n_robots=10_000)
    species = list(s.species_names)
    controls = field_controls(s, 8.2, 10.0)

    # 1. cost of value and gradient against one forward run, in the same run. "Forward run": the
    # value alone from the same engine (the numba flux scheme of the adjoint, no tape).
    g = Gradient(s, controls, "ratio@6.2", fv=fv)
    g2 = Gradient(s, controls, ["eta_poll@6.2", "eta_waste@6.2"], fv=fv)
    p = controls.vector()
    g.value(p), g.value_and_grad(p), g2.values_and_jacobian(p)  # compile (numba: cached on disk)
    t_fwd = best_of(lambda: g.value(p))
    t_vg = best_of(lambda: g.value_and_grad(p))
    t_jac = best_of(lambda: g2.values_and_jacobian(p))
    t_numba = best_of(
        lambda: simulate(s, "macro", fv={**fv, "advection": "flux", "diffusion": "coupled", "dt": g.model.dt_max}), 2
    )
    t_default = best_of(lambda: simulate(s, "macro"), 2)
    ratio_vg, ratio_jac = t_vg / t_fwd, t_jac / t_fwd
    print(
        f"cost: forward run (numba flux scheme of the adjoint, refine {a.refine}, {g.model.n_steps} steps) "
        f"{t_fwd:.3f} s; value + whole gradient ({controls.size} controls) {t_vg:.3f} s: ratio {ratio_vg:.2f}; "
        f"2 values + Jacobian {t_jac:.3f} s: ratio {ratio_jac:.2f}; FluxSolver forward (simulate, same steps) "
        f"{t_numba:.3f} s (value+gradient / it {t_vg / t_numba:.2f}); default macro run {t_default:.3f} s "
        f"(value+gradient / it {t_vg / t_default:.2f}); tape {g.adjoint.keep_stages and 'stages' or 'step starts'}",
        flush=True,
    )
    if a.jax:
        gj = Gradient(s, controls, "ratio@6.2", fv=fv, engine="jax")
        t0 = time.perf_counter()
        gj.value(p), gj.value_and_grad(p)
        t_compile = time.perf_counter() - t0
        t_jf, t_jvg = best_of(lambda: gj.value(p)), best_of(lambda: gj.value_and_grad(p))
        print(
            f"JAX engine: forward {t_jf:.3f} s, value+gradient {t_jvg:.3f} s (ratio {t_jvg / t_jf:.2f}), first "
            f"calls (XLA compile) {t_compile:.1f} s; numba value+gradient / JAX forward {t_vg / t_jf:.2f}",
            flush=True,
        )

    if a.cost_only:
        return
    base_poll, base_waste = metrics_of(g.model.masses(p), species)
    rows = {}
    t0 = time.perf_counter()

    def store(name):  # with --save, every evaluation is kept: a second run replays it
        return dict(checkpoint=os.path.join(a.save, f"{name}.json"), resume=True) if a.save else {}

    if a.save:
        os.makedirs(a.save, exist_ok=True)
    A = optimize_controls(s, controls, "ratio@6.2", budget=a.budget, smoothness=(1e-3, 1e-3), fv=fv, **store("A"))
    cost_A = A.sizes["evaluation"] * ratio_vg
    rows["gradient: ratio (100 controls)"] = (A, cost_A, time.perf_counter() - t0)
    t0 = time.perf_counter()
    B = optimize_controls(
        s,
        controls,
        "eta_poll@6.2",
        limits=[Limit("eta_waste@6.2", upper=float(base_waste))],
        solver="SLSQP",
        budget=a.budget,
        smoothness=(1e-3, 1e-3),
        fv=fv,
        **store("B"),
    )
    rows[f"gradient: eta_poll, eta_waste <= {base_waste:.4f}"] = (
        B,
        B.sizes["evaluation"] * ratio_jac,
        time.perf_counter() - t0,
    )
    best_A = json.loads(A.attrs["best"])["ratio@6.2"]
    print(
        f"gradient ratio design: {A.attrs['best']} ({A.attrs['message']}); Par 1 on this model: "
        f"ratio {base_poll / base_waste:.4g}, eta_poll {base_poll:.4g}, eta_waste {base_waste:.4g}",
        flush=True,
    )
    if a.figure:
        figure(A, a.figure)
    budget_fwd = int(round(cost_A))
    first_order(g, controls, A, "ratio design")

    # the constant family by the same gradient method: one v (<= v_max, Par 1's D) and one k
    vmax = flight_speed_limit(s, "flight")
    constant = Controls(
        (
            ControlField(
                ("velocity", "flight", 0),
                ("t",),
                (np.array([0.0, 6.2]),),
                np.array([min(8.2, vmax)]),
                lower=V_MIN,
                upper=vmax,
                name="v",
            ),
            Constant(("k", tuple(range(16))), 10.0, K_MIN, K_MAX, name="k"),
        )
    )
    t0 = time.perf_counter()
    K = optimize_controls(s, constant, "ratio@6.2", budget=a.budget, fv=fv, **store("K"))
    rows["gradient: constant (k, v), v <= v_max"] = (K, K.sizes["evaluation"] * ratio_vg, time.perf_counter() - t0)
    print(f"gradient constant design: {K.attrs['best']} ({K.attrs['message']})", flush=True)
    first_order(Gradient(s, constant, "ratio@6.2", fv=fv), constant, K, "constant design")

    # CMA-ES over the paper's constants: v and k, D tied to the top speed (Table I's rule)
    dt = s.time.dt
    v_hi = 14.0
    paper = Controls(
        (
            ControlField(
                ("velocity", "flight", 0),
                ("t",),
                (np.array([0.0, 6.2]),),
                np.array([8.2]),
                lower=V_MIN,
                upper=v_hi,
                name="v",
            ),
            Constant(("k", tuple(range(16))), 10.0, K_MIN, K_MAX, name="k"),
            Constant(("D_act", "flight"), constrained_D(8.2, dt), 0.0, constrained_D(V_MIN, dt), name="D"),
        )
    )
    from adrswarm.adjoint.flux import FluxModel

    pm = FluxModel(s, paper, fv=fv)
    t0 = time.perf_counter()
    x, best_paper, _, n_paper = cma_search(
        pm,
        lambda x: np.array([x[0], x[1], constrained_D(x[0], dt)]),
        [8.2, 10.0],
        [V_MIN, K_MIN],
        [v_hi, K_MAX],
        budget_fwd,
        a.seed,
    )
    C = paper.with_vector([x[0], x[1], constrained_D(x[0], dt)])
    rows["CMA-ES: paper's (k, v, D)"] = (C, n_paper, time.perf_counter() - t0)
    # CMA-ES over the same 100 controls
    fm = FluxModel(s, controls, fv=fv)
    lo, hi = controls.bounds()
    t0 = time.perf_counter()
    x, best_full, reached, n_full = cma_search(fm, lambda x: x, p, lo, hi, budget_fwd, a.seed, target=best_A)
    rows["CMA-ES: same 100 controls"] = (controls.with_vector(x), n_full, time.perf_counter() - t0)

    print(
        f"\nbudget: {A.sizes['evaluation']} gradient evaluations = {cost_A:.0f} forward-run equivalents; "
        f"CMA-ES over the 100 controls reached the gradient design's ratio {best_A:.4g}: "
        f"{'after ' + str(reached) + ' forward runs' if reached else 'no, not within ' + str(n_full)}"
    )
    table = []
    base = s
    designs = [("Par 1 (k = 10, v = 8.2)", base, None, 0)]
    for name, (obj, cost, _wall) in rows.items():
        designed = design_scenario(obj) if hasattr(obj, "attrs") else apply_controls(s, obj)
        designs.append((name, designed, obj, cost))
    if a.save:
        os.makedirs(a.save, exist_ok=True)
        for i, (_name, designed, _obj, _cost) in enumerate(designs):
            designed.to_toml(os.path.join(a.save, f"design{i}.toml"))
        print(f"designs saved in {a.save}", flush=True)
    micro_rows = range(len(designs)) if a.micro is None else {int(i) for i in a.micro.split(",")}
    for i, (name, designed, _obj, cost) in enumerate(designs):
        res = verify(designed, a.members if i in micro_rows else 0, a.seed)
        table.append((name, cost, res))
        print(f"verified {name}: {res}", flush=True)
    print(
        "\n| design | cost [forward runs] | macro ratio | macro eta_poll | macro eta_waste | micro ratio (95 %) "
        "| micro eta_poll (95 %) | micro eta_waste (95 %) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name, cost, res in table:
        mr, mp, mw = res["macro"]
        micro = (
            " | ".join(f"{m:.4g} [{lo_:.4g}, {hi_:.4g}]" for m, lo_, hi_ in res["micro"])
            if res["micro"]
            else "not run | not run | not run"
        )
        print(f"| {name} | {cost:.0f} | {mr:.4g} | {mp:.4g} | {mw:.4g} | {micro} |")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(
                {
                    "cost": {
                        "forward": t_fwd,
                        "value_and_grad": t_vg,
                        "values_and_jacobian_2": t_jac,
                        "numba_flux": t_numba,
                        "default_macro": t_default,
                    },
                    "table": [(n, c, r) for n, c, r in table],
                    "design_vx": A["design_vx"].values.tolist(),
                    "design_k": A["design_k"].values.tolist(),
                    "base": [base_poll, base_waste],
                },
                f,
                indent=1,
            )


if __name__ == "__main__":
    main()
