r"""``adrswarm sweep`` and ``adrswarm optimize``: design studies from the command line.

    adrswarm sweep pollination --vary k=1:15:1 --objective ratio@6.2 --out sweep.nc
    adrswarm optimize pollination -p t_end=6.2 --var v=2:14 --var k=1:15 --tie-flight-speed 16.4 \
        --objective ratio@6.2 --method cma --budget 60 --out opt.nc --verify 8 --policy best.json

Both run through Dask (a LocalCluster of ``--workers`` processes, or ``--scheduler ADDRESS``),
cache every run in ``--cache DIR`` (so a killed study rerun resumes), show progress bars and save
one NetCDF Dataset.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

import click

from adrswarm.cli.args import SEED, FiniteFloat, check_outputs, r_e_option
from adrswarm.cli.errors import common_options, progress_enabled, say

__all__ = ["sweep_cmd", "optimize_cmd"]


def _study_options(func):
    """Options shared by every study command (same names everywhere)."""
    options = [
        click.option(
            "--objective",
            "objectives",
            multiple=True,
            required=True,
            help="NAME[@T] (eta_poll, eta_waste, ratio, pollinated, robots_lost, mass[A+B]; min:/max: prefix) "
            "or module:function[@T].",
        ),
        click.option(
            "--model", "-m", type=click.Choice(["macro", "micro", "wellmixed"]), default="macro", show_default=True
        ),
        click.option("--param", "-p", multiple=True, help="Built-in scenario argument fixed for the study, KEY=VALUE."),
        click.option("--option", "-O", "options", multiple=True, help="Model option, KEY=VALUE."),
        click.option(
            "--tie-flight-speed",
            type=FiniteFloat(0, strict=True),
            default=None,
            help="Set D from v so that max|v| + 2 sigma/dt equals this top speed [length/time].",
        ),
        click.option(
            "--max-flight-speed",
            type=FiniteFloat(0, strict=True),
            default=None,
            help="Refuse points whose policy needs a faster flight [length/time].",
        ),
        click.option(
            "--scheduler", default=None, help="Address of a running Dask scheduler (default: a LocalCluster)."
        ),
        click.option(
            "--workers", type=click.IntRange(min=1), default=None, help="LocalCluster worker processes [default: 2]."
        ),
        click.option(
            "--cache",
            "cache_dir",
            type=click.Path(file_okay=False),
            default=None,
            help="Run cache directory (default: $ADRSWARM_CACHE or ~/.cache/adrswarm/runs).",
        ),
        click.option("--no-cache", is_flag=True, help="Do not read or write the run cache."),
        click.option("--out", "-o", type=click.Path(dir_okay=False), required=True, help="Dataset file (NetCDF)."),
        click.option("--overwrite", is_flag=True, help="Replace an existing output file."),
        click.option("--progress/--no-progress", default=None, help="Progress bar (default: on in a terminal)."),
    ]
    for option in reversed(options):
        func = option(func)
    return func


@dataclass
class _Study:
    """A study command's checked arguments; ``run`` the settings that every design function
    (sweep, optimize, ensemble) takes the same way (:class:`adrswarm.design.settings.RunSettings`)."""

    out: Path
    overwrite: bool
    template: object
    objectives: list
    run: object


def _setup(scenario, shared: dict, also_written=()) -> _Study:
    """Everything a study needs from the options of :func:`_study_options`, every argument
    checked (the outputs too) before any work."""
    from adrswarm.design.objectives import parse_objective
    from adrswarm.design.settings import RunSettings
    from adrswarm.design.variables import FlightSpeedTie, ScenarioTemplate
    from adrswarm.policy import RobotConstraints
    from adrswarm.scenarios import parse_assignments

    out, overwrite = Path(shared["out"]), shared["overwrite"]
    check_outputs(out, *also_written, overwrite=overwrite)
    template = ScenarioTemplate.from_arg(scenario, shared["param"])
    objectives = [parse_objective(o) for o in shared["objectives"]]
    tie, vmax = shared["tie_flight_speed"], shared["max_flight_speed"]
    run = RunSettings(
        model=shared["model"],
        options=parse_assignments(shared["options"], "--option"),
        ties=(FlightSpeedTie(tie),) if tie is not None else (),
        constraints=RobotConstraints(max_flight_speed=vmax) if vmax is not None else None,
        cache=False if shared["no_cache"] else shared["cache_dir"],
        scheduler=shared["scheduler"],
        workers=shared["workers"],
        progress=progress_enabled(shared["progress"]),
    )
    return _Study(out, overwrite, template, objectives, run)


def _save(ds, out: Path, overwrite: bool) -> None:
    from adrswarm.result import save_result

    ds.attrs["command"] = " ".join(sys.argv)
    for name in [v for v in ds.data_vars if ds[v].dtype == object]:
        ds[name] = ds[name].astype(str)
    save_result(ds, out, overwrite=overwrite)


@click.command("sweep")
@click.argument("scenario")
@click.option(
    "--vary",
    multiple=True,
    required=True,
    help="NAME=VALUES: start:stop:step (stop included), start:stop:Nj, or a,b,c. Repeat for a grid.",
)
@click.option("--seed", type=SEED, default=None, help="Seed of every run (micro model).")
@_study_options
@common_options
def sweep_cmd(scenario, vary, seed, **shared):
    """Run MODEL over a grid of parameter values of SCENARIO and save the objectives as a Dataset.

    Names are built-in scenario arguments (k, v, D, ...) or dotted paths into a scenario file
    (reactions[*].k, motions.flight.D_act).
    """
    from adrswarm.design.sweep import best, parse_values, sweep

    s = _setup(scenario, shared)
    grid = {}
    for item in vary:
        if "=" not in item:
            raise click.BadParameter(f"{item!r} must look like NAME=VALUES", param_hint="--vary")
        name, values = item.split("=", 1)
        if name.strip() in grid:
            raise click.BadParameter(
                f"{name.strip()!r} is varied twice; give all its values in one --vary", param_hint="--vary"
            )
        grid[name.strip()] = parse_values(values)
    ds = sweep(s.template, grid, s.objectives, seed=seed, settings=s.run)
    _save(ds, s.out, s.overwrite)
    say(
        f"{ds.attrs['n_points']} points ({ds.attrs['n_computed']} computed, {ds.attrs['n_cached']} from the cache, "
        f"{ds.attrs['n_infeasible']} infeasible) on {ds.attrs['n_workers']} workers "
        f"in {ds.attrs['wall_time_s']:.2f} s -> {s.out}"
    )
    for o in s.objectives:
        try:
            click.echo(f"best {o.name} ({o.sense}): {json.dumps(best(ds, o.name))}")
        except ValueError as exc:
            click.echo(f"best {o.name}: {exc}")


def _parse_variable(text: str):
    from adrswarm.design.variables import Variable

    if "=" not in text:
        raise click.BadParameter(f"{text!r} must look like NAME=LOW:HIGH[:log]", param_hint="--var")
    name, spec = text.split("=", 1)
    parts = spec.split(":")
    if len(parts) not in (2, 3) or (len(parts) == 3 and parts[2] != "log"):
        raise click.BadParameter(f"{text!r} must look like NAME=LOW:HIGH[:log]", param_hint="--var")
    try:
        low, high = float(parts[0]), float(parts[1])
    except ValueError:
        raise click.BadParameter(f"{text!r}: bounds must be numbers", param_hint="--var") from None
    return Variable(name.strip(), low, high, log=len(parts) == 3)


def _gradient_design(
    s, fields, constants, limits, solver, smoothness, refine, checkpoint, resume, budget, tol, policy_out
):
    """``optimize --method gradient``: the controls from text, optimize_controls, the design saved."""
    from adrswarm.adjoint import Controls
    from adrswarm.adjoint.specs import parse_constant, parse_field, parse_limit
    from adrswarm.design.optimal_control import optimize_controls
    from adrswarm.policy import Policy

    scenario = s.template.build({})
    try:
        weights = tuple(float(w) for w in smoothness.split(","))
        controls = Controls(
            tuple(parse_field(f, scenario) for f in fields) + tuple(parse_constant(c, scenario) for c in constants)
        )
        ds = optimize_controls(
            scenario,
            controls,
            s.objectives[0],
            limits=[parse_limit(x) for x in limits],
            solver=solver,
            budget=budget,
            tol=tol,
            smoothness=weights,
            fv={"refine": refine},
            checkpoint=checkpoint,
            resume=resume,
            progress=s.run.progress,
        )
    except ValueError as exc:
        raise click.UsageError(str(exc)) from None
    _save(ds, s.out, s.overwrite)
    say(
        f"gradient ({solver}): {ds.attrs['n_evaluations']} evaluations of {ds.attrs['n_controls']} controls in "
        f"{ds.attrs['wall_time_s']:.2f} s; {ds.attrs['message']}"
    )
    click.echo(f"best: {ds.attrs['best']}  -> {s.out}")
    if policy_out:
        if "policy" not in ds.attrs:
            raise click.ClickException(f"the design's policy cannot be flown: {ds.attrs.get('policy_problems')}")
        from adrswarm.policy import save_policy

        policy = Policy.model_validate_json(ds.attrs["policy"])
        say(f"policy of the design -> {save_policy(policy, policy_out, overwrite=s.overwrite)}")


@click.command("optimize")
@click.argument("scenario")
@click.option("--var", "variables", multiple=True, help="NAME=LOW:HIGH[:log], a decision variable.")
@click.option(
    "--method",
    type=click.Choice(["cma", "L-BFGS-B", "Nelder-Mead", "Powell", "bounded", "gradient"]),
    default="cma",
    show_default=True,
)
@click.option(
    "--field",
    "fields",
    multiple=True,
    help="gradient: a designed field, TARGET=GRID:LOW:HIGH[:START], e.g. v.flight.x=x8,y3,t4:1:8.2.",
)
@click.option(
    "--constant",
    "constants",
    multiple=True,
    help="gradient: a designed constant, k[.R,...]=LOW:HIGH[:START] or D_act.MOTION=LOW:HIGH[:START].",
)
@click.option("--limit", "limits", multiple=True, help="gradient: OBJECTIVE<=BOUND or >=BOUND (SLSQP, trust-constr).")
@click.option(
    "--solver",
    type=click.Choice(["L-BFGS-B", "SLSQP", "trust-constr"]),
    default="L-BFGS-B",
    show_default=True,
    help="gradient: the scipy optimiser.",
)
@click.option(
    "--smoothness",
    default="0,0",
    show_default=True,
    help="gradient: weights of the smoothness penalty in space and time, WX,WT.",
)
@click.option(
    "--refine",
    type=click.IntRange(min=1),
    default=2,
    show_default=True,
    help="gradient: FV cells per output cell of the differentiated model.",
)
@click.option(
    "--checkpoint",
    type=click.Path(dir_okay=False),
    default=None,
    help="gradient: keep every evaluation here (resumable).",
)
@click.option("--resume", is_flag=True, help="gradient: replay the --checkpoint file and go on.")
@click.option("--budget", type=click.IntRange(min=1), default=60, show_default=True, help="Most model evaluations.")
@click.option("--popsize", type=click.IntRange(min=2), default=None, help="CMA-ES population (default: cma's).")
@click.option(
    "--sigma0",
    type=FiniteFloat(0, strict=True),
    default=0.3,
    show_default=True,
    help="CMA-ES initial step (unit cube).",
)
@click.option("--tol", type=FiniteFloat(0, strict=True), default=1e-6, show_default=True, help="Stopping tolerance.")
@click.option("--x0", "x0", multiple=True, help="Start value, NAME=VALUE (default: the centre of the bounds).")
@click.option(
    "--seed", type=click.IntRange(0, 2**32 - 1), default=0, show_default=True, help="Optimizer seed (CMA-ES)."
)
@click.option("--run-seed", type=SEED, default=None, help="Seed of every model run (micro model).")
@click.option(
    "--verify", type=click.IntRange(min=0), default=0, help="Micro-model ensemble size to verify the optimum."
)
@click.option("--verify-seed", type=SEED, default=0, show_default=True, help="Seed of the verification ensemble.")
@r_e_option("Sensing radius of the exported and verified policy")
@click.option(
    "--policy",
    "policy_out",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write the optimum's control policy (JSON).",
)
@_study_options
@common_options
def optimize_cmd(
    scenario,
    variables,
    method,
    budget,
    popsize,
    sigma0,
    tol,
    x0,
    seed,
    run_seed,
    verify,
    verify_seed,
    r_e,
    policy_out,
    fields,
    constants,
    limits,
    solver,
    smoothness,
    refine,
    checkpoint,
    resume,
    **shared,
):
    """Optimize the first --objective of SCENARIO over the --var bounds and save every evaluation.

    --method gradient designs whole fields (--field) and constants (--constant) by gradients of
    the macro model (docs/optimal-control.md); --policy then writes the design's policy.

    --policy writes the optimum's per-robot policy; with --verify N that policy is flown N times
    in the micro model (encounter="policy") and each objective's mean and 95 % interval are
    printed (and saved beside OUT as .verify.nc).
    """
    from adrswarm.design.ensemble import ensemble
    from adrswarm.design.evaluate import Evaluator
    from adrswarm.design.executor import open_client
    from adrswarm.design.optimize import best_point, optimize
    from adrswarm.design.sweep import var_name
    from adrswarm.policy import apply_policy, from_scenario, save_policy
    from adrswarm.scenarios import parse_assignments

    verify_out = Path(shared["out"]).with_suffix(".verify.nc") if verify else None
    s = _setup(scenario, shared, also_written=(policy_out, verify_out))
    if method == "gradient":
        _gradient_design(
            s, fields, constants, limits, solver, smoothness, refine, checkpoint, resume, budget, tol, policy_out
        )
        return
    if not variables:
        raise click.UsageError("give at least one --var (or --method gradient with --field/--constant)")
    variables = [_parse_variable(v) for v in variables]
    start = {k: float(v) for k, v in parse_assignments(x0, "--x0").items()}
    # optimize() checks its own arguments and only then starts its cluster.
    ds = optimize(
        s.template,
        variables,
        s.objectives[0],
        method=method,
        x0=start,
        budget=budget,
        popsize=popsize,
        sigma0=sigma0,
        tol=tol,
        seed=seed,
        also=s.objectives[1:],
        run_seed=run_seed,
        settings=s.run,
    )
    _save(ds, s.out, s.overwrite)
    say(
        f"{method}: {ds.attrs['n_evaluations']} evaluations ({ds.attrs['n_cached']} from the cache) in "
        f"{ds.attrs['wall_time_s']:.2f} s; {ds.attrs['message']}"
    )
    try:
        optimum = best_point(ds)
    except ValueError as exc:
        raise click.ClickException(str(exc)) from None
    click.echo(f"optimum: {json.dumps(optimum)}  -> {s.out}")
    assignment = {t: optimum[v.name] for v in variables for t in v.targets}
    evaluator = Evaluator(s.template, tuple(s.objectives), s.run.model, dict(s.run.options), None, tuple(s.run.ties))
    if not (policy_out or verify):
        return
    # The optimum's policy; an unflyable one stops here with every reason (the Dataset is saved).
    policy = from_scenario(evaluator.scenario(assignment), constraints=s.run.constraints, r_e=r_e)
    if policy_out:
        say(f"policy of the optimum -> {save_policy(policy, policy_out, overwrite=s.overwrite)}")
    if verify:
        # Verification runs what the robots would run: the exported policy, in the micro model.
        flown = apply_policy(evaluator.scenario(assignment), policy)
        with open_client(None, s.run.scheduler, s.run.workers) as client:
            ens = ensemble(
                flown,
                s.objectives,
                n=verify,
                seed=verify_seed,
                model="micro",
                cache=s.run.cache,
                client=client,
                progress=s.run.progress,
            )
        _save(ens, verify_out, s.overwrite)
        for o in s.objectives:
            k = var_name(o.name)
            click.echo(
                f"micro x{verify} (policy): {o.name} = {float(ens[k + '_mean']):.6g} "
                f"[{float(ens[k + '_low']):.6g}, {float(ens[k + '_high']):.6g}] (95 %) -> {verify_out}"
            )
