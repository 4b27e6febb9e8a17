r"""Variability: what the micro model shows over seeds and the macro model cannot.

For Par 1 and Par 2 (``plan.n_robots`` robots, ``plan.seeds`` seeds) the masses of P1, P2 and W
are drawn as ensemble bands (mean +- one standard deviation) with the macro prediction on top.
Quantified at the end of each flight: the coefficient of variation over seeds, the macro value's
distance from the ensemble mean in ensemble standard deviations and in standard errors of the
mean (a z score: |z| > 3 says the two models' means differ beyond sampling noise), and the
fields: eps of one run against macro, eps of the ensemble-mean field against macro, and the mean
cell-wise standard deviation over seeds.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from adrswarm.compare import compare
from adrswarm.metrics import eta_poll, eta_waste, species_mass, time_index
from adrswarm.plot import plot_mass_bands
from adrswarm.reproduce.accuracy import fv_run
from adrswarm.reproduce.common import Check, Context, Section, Table
from adrswarm.reproduce.plan import population
from adrswarm.reproduce.runs import Run, run_spec

__all__ = ["runs", "analyse", "ensemble_runs", "END"]

END = {"par1": 6.2, "par2": 15.0}
SPECIES = ("P1", "P2", "W")


def ensemble_runs(plan, params: str) -> tuple[list[Run], Run]:
    micro = [run_spec("micro", seed=s, params=params, **population(plan.n_robots)) for s in range(plan.seeds)]
    return micro, run_spec("macro", params=params)


def runs(plan) -> list[Run]:
    out = []
    for params in END:
        micro, macro = ensemble_runs(plan, params)
        out += [*micro, macro, fv_run(params)]
    return out


def analyse(ctx: Context) -> Section:
    plan = ctx.plan
    n = plan.seeds
    sec = Section(
        "variability",
        "Variability over seeds against the deterministic macro prediction",
        intro=f"{n} micro runs ({plan.n_robots} robots) per set; the macro model gives one curve.",
    )
    rows, frows = [], []
    worst_z = worst_z_fv = 0.0
    for params, t_end in END.items():
        micro_runs, macro_run = ensemble_runs(plan, params)
        ens = [ctx.get(r) for r in micro_runs]
        macro = ctx.get(macro_run)
        fv = ctx.get(fv_run(params))
        fig = plot_mass_bands(
            ens, SPECIES, reference=macro, title=f"{params}: micro ensemble (band: mean +- sd) and macro (dashed)"
        )
        sec.figures.append((ctx.save(fig, f"variability_{params}.png"), f"{params}: masses of P1, P2, W over time."))
        metrics = {s: (lambda r, t, s=s: species_mass(r, s, t)) for s in SPECIES}
        metrics.update({"eta_poll": eta_poll, "eta_waste": eta_waste})
        for name, f in metrics.items():
            vals = np.array([f(r, t_end) for r in ens])
            mean, sd = vals.mean(), vals.std(ddof=1)
            row = [params, name, t_end, float(mean), float(sd), float(sd / abs(mean)) if mean else 0.0]
            zs = []
            for ref in (macro, fv):
                value = float(f(ref, t_end))
                zs.append((value - mean) / (sd / np.sqrt(n)) if sd > 0 else 0.0)
                row += [value, float(zs[-1])]
            worst_z, worst_z_fv = max(worst_z, abs(zs[0])), max(worst_z_fv, abs(zs[1]))
            rows.append(row)
        mean_field = xr.concat(ens, dim="seed").mean("seed")
        mean_field.attrs = ens[0].attrs
        single = compare(ens[0], macro)
        of_mean = compare(mean_field, macro)
        sd_field = xr.concat([r["concentration"] for r in ens], dim="seed").std("seed", ddof=1)
        for s in ("P1", "P2"):
            i = time_index(single, t_end)
            frows.append(
                [
                    params,
                    s,
                    t_end,
                    float(single["eps"].isel(time=i).sel(species=s)),
                    float(of_mean["eps"].isel(time=i).sel(species=s)),
                    float(sd_field.isel(time=time_index(ens[0], t_end)).sel(species=s).mean()),
                ]
            )
    sec.tables.append(
        Table(
            caption=f"End-of-flight masses and metrics over {n} seeds: micro mean, sd, coefficient of variation; "
            "the paper's SPH and the finite-volume PDE solution, each with z = (value - mean)/(sd/sqrt(n))",
            columns=[
                "set",
                "quantity",
                "t [s]",
                "micro mean",
                "micro sd",
                "CV",
                "SPH (paper)",
                "z SPH",
                "FV (PDE)",
                "z FV",
            ],
            rows=rows,
        )
    )
    sec.tables.append(
        Table(
            caption="Fields: eps of seed 0 against macro, eps of the ensemble-mean field against macro, and the "
            "cell-wise standard deviation over seeds averaged over cells (all [mass/ft^2])",
            columns=["set", "species", "t [s]", "eps one run", "eps ensemble mean", "mean cell sd"],
            rows=frows,
        )
    )
    sec.checks.append(
        Check(
            claim="the macro model predicts the micro model's mean but not its variability",
            paper="stated in the conclusions, not quantified",
            measured=f"largest |z| against the ensemble mean ({n} seeds): SPH {worst_z:.1f}, FV {worst_z_fv:.1f}",
            matched=None,
            why="|z| <= 3 means the macro prediction lies within sampling noise of the micro mean; larger |z| "
            "is a systematic difference: the SPH discretisation at the paper's h = 1 ft, and the micro "
            "shortcut's truncated Gaussian (r_sim = 3 sigma captures 98.9 %, so it under-reacts by about 1 %).",
        )
    )
    sec.notes.append(
        "If eps of the ensemble-mean field is well below eps of one run, eps at this N is mostly the micro "
        "model's sampling noise; if they are close, it is a systematic difference between the models."
    )
    return sec
