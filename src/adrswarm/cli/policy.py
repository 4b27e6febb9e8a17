"""``adrswarm policy``: export the per-robot control policy of a scenario as JSON
(``adrswarm policy SCENARIO --out P.json``), and a policy as code for the robot
(``adrswarm policy export P.json --to c DIR``)."""

from __future__ import annotations

from pathlib import Path

import click

from adrswarm.cli.args import FiniteFloat, check_outputs, r_e_option
from adrswarm.cli.errors import common_options, say
from adrswarm.policy import RobotConstraints, from_scenario, save_policy

__all__ = ["policy_cmd"]


class _PolicyGroup(click.Group):
    """``policy SCENARIO ...`` makes a policy (the ``make`` subcommand); ``policy export ...`` exports one."""

    def parse_args(self, ctx, args):
        if args and args[0] not in self.commands and args[0] not in ("--help", "-h"):
            args = ["make", *args]
        return super().parse_args(ctx, args)


@click.group("policy", cls=_PolicyGroup)
def policy_cmd():
    """Make the control policy of a scenario (JSON), or export a policy as robot code.

    \b
    adrswarm policy SCENARIO --out policy.json
    adrswarm policy export policy.json --to c DIR
    """


@policy_cmd.command("make")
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
def make_cmd(scenario, out, param, max_flight_speed, r_e, r_e_min, r_e_max, D_inh, overwrite):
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


@policy_cmd.command("export")
@click.argument("policy_file", type=click.Path(dir_okay=False))
@click.argument("directory", type=click.Path(file_okay=False))
@click.option("--to", "target", type=click.Choice(["c"]), required=True, help="Language of the export.")
@click.option(
    "--scenario",
    default=None,
    help="The scenario the policy was made from, for the tables its fields read (checked by hash).",
)
@click.option("--param", "-p", multiple=True, help="Built-in scenario argument, KEY=VALUE (with --scenario).")
@click.option("--overwrite", is_flag=True, help="Replace existing files in DIRECTORY.")
@common_options
def export_cmd(policy_file, directory, target, scenario, param, overwrite):
    """Write POLICY_FILE as dependency-free C99 (adrs_policy.h, adrs_policy.c) into DIRECTORY;
    exit 1 with one line naming what a robot cannot run (docs/robots.md)."""
    from adrswarm.policy import PolicyError, load_policy
    from adrswarm.robot.codegen import export_c
    from adrswarm.robot.program import program_of

    policy = load_policy(policy_file)
    tables = None
    if scenario is not None:
        from adrswarm.scenarios import scenario_from_arg

        sc = scenario_from_arg(scenario, param)
        if sc.hash != policy.scenario_hash:
            raise PolicyError(
                [
                    f"--scenario {scenario} is not the scenario {policy.scenario!r} the policy was made "
                    f"from (hash {sc.hash[:12]} != {policy.scenario_hash[:12]})"
                ]
            )
        tables = sc.table_data
    paths = export_c(program_of(policy, tables), directory, overwrite=overwrite)
    say("\n".join(f"-> {p}" for p in paths))
