r"""``adrswarm campaign``: multi-flight campaigns, with feedback or a fixed policy.

    adrswarm campaign pollination -p n_robots=2000 -p flowers_per_plant=2000 --flights 6 \
        --move-region 0 1 0 15 --plan-option fv.refine=2 --objective eta_poll --waste eta_waste \
        --target 0.5 --out campaign-feedback

Each flight is flown on ``--model`` (default micro) from the state the last one left; with
``--var`` a receding-horizon controller plans every flight on ``--plan-model`` (default macro)
from the observed state; without, every flight flies the ``--fixed`` values. Every flight's
Result and the summary (``campaign.nc``) are written to the ``--out`` directory.
"""

from __future__ import annotations

import json

import click

from adrswarm.cli.args import FiniteFloat
from adrswarm.cli.errors import common_options, progress_enabled, say

__all__ = ["campaign_cmd"]


@click.command("campaign")
@click.argument("scenario")
@click.option("--flights", type=click.IntRange(1, 1000), required=True, help="Most flights.")
@click.option("--param", "-p", multiple=True, help="Built-in scenario argument, KEY=VALUE.")
@click.option("--var", "variables", multiple=True, help="NAME=LOW:HIGH[:log], decided before every flight.")
@click.option(
    "--target-path",
    "targets",
    multiple=True,
    help="NAME=PATH: the scenario value a --var sets (default: its own name).",
)
@click.option("--fixed", multiple=True, help="NAME=VALUE flown every flight (the fixed policy without --var).")
@click.option(
    "--move-region",
    "moves",
    type=(click.IntRange(min=0), click.IntRange(0, 2), float, float),
    multiple=True,
    metavar="INDEX AXIS LOW HIGH",
    help="Decide where the box of initial[INDEX] lies along AXIS (0 = x): its lower corner in [LOW, HIGH], "
    "its size kept (variable initialINDEX_AXISNAME, e.g. initial0_y; --fixed fixes it).",
)
@click.option(
    "--tie-flight-speed",
    type=FiniteFloat(0, strict=True),
    default=None,
    help="Set D from v so that max|v| + 2 sigma/dt equals this top speed [length/time].",
)
@click.option(
    "--objective",
    default="eta_poll",
    show_default=True,
    help="Progress read after each flight (and planned for), NAME[@T].",
)
@click.option("--waste", default="eta_waste", show_default=True, help="Per-flight cost NAME[@T], or 'none'.")
@click.option("--target", type=FiniteFloat(), default=None, help="Stop once the progress reaches this value.")
@click.option(
    "--model",
    "-m",
    type=click.Choice(["micro", "macro", "wellmixed"]),
    default="micro",
    show_default=True,
    help="The model flown.",
)
@click.option(
    "--plan-model",
    type=click.Choice(["macro", "micro", "wellmixed"]),
    default="macro",
    show_default=True,
    help="The model the controller plans on.",
)
@click.option(
    "--method",
    type=click.Choice(["grid", "cma", "L-BFGS-B", "Nelder-Mead", "Powell", "bounded"]),
    default="grid",
    show_default=True,
    help="Planner: 'grid' sweeps --budget evenly spaced values per variable; the others optimize.",
)
@click.option(
    "--budget",
    type=click.IntRange(min=1),
    default=16,
    show_default=True,
    help="Planning runs per flight (grid: values per variable).",
)
@click.option("--option", "-O", "options", multiple=True, help="Option of the flown model, KEY=VALUE.")
@click.option("--plan-option", multiple=True, help="Option of the planning model, KEY=VALUE.")
@click.option(
    "--lost-fraction",
    type=FiniteFloat(0),
    default=0.0,
    show_default=True,
    help="Fraction of the robots that come home lost before the next flight, in [0, 1).",
)
@click.option(
    "--seed",
    type=click.IntRange(0, 2**62),
    default=0,
    show_default=True,
    help="Seed of flight 1 (flight i: seed + i - 1).",
)
@click.option(
    "--out", "-o", type=click.Path(file_okay=False), required=True, help="Directory for flight-NN.nc and campaign.nc."
)
@click.option(
    "--plot",
    "plot_out",
    type=click.Path(dir_okay=False),
    default=None,
    help="Also plot the summary to this image file.",
)
@click.option("--overwrite", is_flag=True, help="Replace existing output files.")
@click.option("--progress/--no-progress", default=None, help="Progress bar (default: on in a terminal).")
@common_options
def campaign_cmd(
    scenario,
    flights,
    param,
    variables,
    targets,
    fixed,
    moves,
    tie_flight_speed,
    objective,
    waste,
    target,
    model,
    plan_model,
    method,
    budget,
    options,
    plan_option,
    lost_fraction,
    seed,
    out,
    plot_out,
    overwrite,
    progress,
):
    """Fly up to FLIGHTS flights of SCENARIO over one field, carrying the flowers' state over."""
    from adrswarm.cli.design import _parse_variable
    from adrswarm.design.campaign import FixedPolicy, RecedingHorizon, campaign, moving_region
    from adrswarm.design.objectives import parse_objective
    from adrswarm.design.variables import FlightSpeedTie, ScenarioTemplate
    from adrswarm.scenarios import parse_assignments

    if not 0 <= lost_fraction < 1:
        raise click.BadParameter(f"must lie in [0, 1), got {lost_fraction}", param_hint="--lost-fraction")
    template = ScenarioTemplate.from_arg(scenario, param)
    fixed_values = {}
    for item in fixed:  # NAME=VALUE, NAME a variable or a dotted path (kept whole, not nested)
        name, sep, value = item.partition("=")
        try:
            fixed_values[name.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep or not name.strip():
            raise click.BadParameter(f"{item!r} must look like NAME=NUMBER", param_hint="--fixed")
    ties, moved = [], []
    for index, axis, low, high in moves:
        try:
            template, variable, keep = moving_region(template.build({}), index, axis, low, high)
        except ValueError as exc:  # bounds, or a region that is not a box
            raise click.BadParameter(str(exc), param_hint="--move-region") from None
        ties.append(keep)
        if variable.name in fixed_values:
            fixed_values[variable.targets[0]] = fixed_values.pop(variable.name)
        else:
            moved.append(variable)
    paths = {}
    for item in targets:
        name, sep, path = item.partition("=")
        if not sep or not path.strip():
            raise click.BadParameter(f"{item!r} must look like NAME=PATH", param_hint="--target-path")
        paths[name.strip()] = path.strip()
    parsed = [_parse_variable(v) for v in variables]
    unknown = sorted(set(paths) - {v.name for v in parsed})
    if unknown:
        raise click.BadParameter(f"{', '.join(unknown)} is not a --var", param_hint="--target-path")
    parsed = tuple(
        type(v)(v.name, v.lower, v.upper, targets=(paths[v.name],) if v.name in paths else (), log=v.log)
        for v in parsed
    ) + tuple(moved)
    if tie_flight_speed is not None:
        ties.append(FlightSpeedTie(tie_flight_speed))
    progress_obj = parse_objective(objective)
    waste_obj = None if waste == "none" else parse_objective(waste)
    if parsed:
        controller = RecedingHorizon(
            parsed,
            progress_obj,
            model=plan_model,
            method=method,
            budget=budget,
            options=parse_assignments(plan_option, "--plan-option"),
            fixed=fixed_values,
        )
    else:
        controller = FixedPolicy(fixed_values)
    ds = campaign(
        template,
        controller,
        flights=flights,
        progress_objective=progress_obj,
        waste_objective=waste_obj,
        target=target,
        model=model,
        options=parse_assignments(options, "--option"),
        ties=ties,
        lost_fraction=lost_fraction,
        seed=seed,
        out=out,
        overwrite=overwrite,
        show_progress=progress_enabled(progress),
    )
    for i in range(ds.sizes["flight"]):
        decided = {
            k.split(":", 1)[1]: round(float(ds[k].values[i]), 6) for k in ds.data_vars if k.startswith("decision:")
        }
        click.echo(
            f"flight {i + 1}: {json.dumps(decided)} robots {ds['robots_flown'].values[i]:.0f} -> "
            f"{progress_obj.name} {ds['progress'].values[i]:.4f} (predicted {ds['predicted'].values[i]:.4f}), "
            f"waste {ds['waste'].values[i]:.4f}"
        )
    say(
        f"{ds.sizes['flight']} flights, flights to target: {ds.attrs['flights_to_target']}, "
        f"total waste {float(ds['total_waste'].values[-1]):.4f} -> {out}/campaign.nc"
    )
    if plot_out:
        from adrswarm.design.campaign_plot import plot_campaign

        say(f"plot -> {plot_campaign([ds], plot_out, labels=[controller.describe()], overwrite=overwrite)}")
