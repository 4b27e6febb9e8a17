"""``adrswarm policy``: export the per-robot control policy of a scenario as JSON."""

from __future__ import annotations

from pathlib import Path

import click

from adrswarm.cli.args import FiniteFloat, check_outputs, r_e_option
from adrswarm.cli.errors import common_options, say
from adrswarm.policy import RobotConstraints, from_scenario, save_policy

__all__ = ["policy_cmd"]


@click.command("policy")
@click.argument("scenario")
@click.option("--out", "-o", type=click.Path(dir_okay=False), required=True, help="Policy file (JSON).")
@click.option("--param", "-p", multiple=True, help="Built-in scenario argument, KEY=VALUE.")
@click.option(
    "--max-flight-speed",
    type=FiniteFloat(0, strict=True),
    default=None,
    help="Robot top speed [length/time] (default: scenario metadata).",
)
@r_e_option()
@click.option(
    "--r-e-min", type=FiniteFloat(0), default=None, help="Smallest sensing radius the sensor supports [length]."
)
@click.option(
    "--r-e-max",
    type=FiniteFloat(0, strict=True),
    default=None,
    help="Largest sensing radius the sensor supports [length].",
)
@click.option("--d-inh", "D_inh", type=FiniteFloat(0), default=None, help="Robot inherent noise D_inh [length^2/time].")
@click.option("--overwrite", is_flag=True, help="Replace an existing output file.")
@common_options
def policy_cmd(scenario, out, param, max_flight_speed, r_e, r_e_min, r_e_max, D_inh, overwrite):
    """Export the control policy of SCENARIO (TOML file or built-in) as JSON; exit 1 with every
    reason when the robots cannot run it."""
    from adrswarm.scenarios import scenario_from_arg

    out = Path(out)
    check_outputs(out, overwrite=overwrite)
    sc = scenario_from_arg(scenario, param)
    given = {"max_flight_speed": max_flight_speed, "r_e_min": r_e_min, "r_e_max": r_e_max, "D_inh": D_inh}
    base = RobotConstraints.from_metadata(sc.metadata).model_dump()
    constraints = RobotConstraints(**{**base, **{k: v for k, v in given.items() if v is not None}})
    policy = from_scenario(sc, constraints=constraints, r_e=r_e)
    save_policy(policy, out, overwrite=overwrite)
    say(policy.summary() + f"\n-> {out}")
