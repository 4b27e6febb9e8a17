"""The ``adrswarm`` command line. Subcommands import their modules lazily, so ``--help`` is fast.

Each subcommand is a click command living in the module that owns the concept; this file only
names them (``_COMMANDS``) and holds the foundation's own commands (run, validate, info).
"""

from __future__ import annotations

import importlib
import json
import sys
import time
from pathlib import Path

import click

_COMMANDS = {
    "run": ("adrswarm.cli", "run_cmd", "Run a model on a scenario file or built-in and save the Result."),
    "validate": ("adrswarm.cli", "validate_cmd", "Check a scenario file and list every problem."),
    "info": ("adrswarm.cli", "info_cmd", "Print versions, threads and numba settings."),
    "compare": ("adrswarm.cli", "compare_cmd", "Compare two saved Results (eps per species and time)."),
    "plot": ("adrswarm.plot", "plot_cmd", "Plot a saved Result: fields and masses."),
    "reproduce": ("adrswarm.reproduce", "reproduce_cmd", "Reproduce the paper's figures and tables."),
    "policy": ("adrswarm.policy", "policy_cmd", "Export the per-robot control policy of a scenario."),
    "sweep": ("adrswarm.design.cli", "sweep_cmd", "Sweep parameters with the macro model."),
    "optimize": ("adrswarm.design.cli", "optimize_cmd", "Optimize parameters for an objective."),
}


class _LazyGroup(click.Group):
    def list_commands(self, ctx):
        return list(_COMMANDS)

    def get_command(self, ctx, name):
        if name not in _COMMANDS:
            return None
        module, attr, help_text = _COMMANDS[name]
        try:
            return getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            reason = str(exc)

            @click.command(name=name, help=f"{help_text} (unavailable: {reason})")
            def _unavailable():
                raise click.ClickException(f"'{name}' is not available in this installation: {reason}")

            return _unavailable

    def format_commands(self, ctx, formatter):
        rows = [(name, help_text) for name, (_, _, help_text) in _COMMANDS.items()]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=_LazyGroup)
@click.version_option(package_name="adrswarm")
def main():
    """adrswarm: design robot-swarm control policies with advection-diffusion-reaction models."""


def parse_assignments(pairs: tuple[str, ...], what: str) -> dict:
    """``("k=3", "encounter=policy", "fv.refine=4")`` to ``{"k": 3, "encounter": "policy",
    "fv": {"refine": 4}}`` (values as TOML; a dotted key names a nested option)."""
    import tomllib

    out = {}
    for pair in pairs:
        if "=" not in pair:
            raise click.BadParameter(f"{pair!r} must look like KEY=VALUE", param_hint=what)
        key, raw = pair.split("=", 1)
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        *parents, leaf = [part.strip() for part in key.split(".")]
        target = out
        for part in parents:
            target = target.setdefault(part, {})
            if not isinstance(target, dict):
                raise click.BadParameter(f"{pair!r}: {part} is given both as a value and as a table", param_hint=what)
        target[leaf] = value
    return out


def scenario_from_arg(spec: str, params: tuple[str, ...] = ()):
    """A Scenario from a TOML path or a built-in name (with ``--param`` overrides)."""
    from adrswarm.scenario import load_scenario
    from adrswarm.scenarios import BUILTINS, builtin

    if spec in BUILTINS and not Path(spec).exists():
        return builtin(spec, **parse_assignments(params, "--param"))
    if params:
        raise click.UsageError("--param applies to built-in scenarios only; edit the TOML file instead")
    return load_scenario(spec)


def _fail_on_scenario_error(func):
    import functools

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        from adrswarm.scenario import ScenarioError

        try:
            return func(*args, **kwargs)
        except ScenarioError as exc:
            click.echo(str(exc), err=True)
            sys.exit(1)

    return wrapper


@click.command("run")
@click.argument("scenario")
@click.option("--model", "-m", type=click.Choice(["micro", "macro", "wellmixed"]), default="macro", show_default=True)
@click.option("--out", "-o", type=click.Path(dir_okay=False), required=True, help="Result file (NetCDF).")
@click.option("--seed", type=int, default=None, help="Random seed (micro model).")
@click.option("--param", "-p", multiple=True, help="Built-in scenario argument, KEY=VALUE (e.g. params=\"par2\", k=3).")
@click.option("--option", "-O", "options", multiple=True, help="Model option, KEY=VALUE (e.g. encounter=\"policy\").")
@click.option("--overwrite", is_flag=True, help="Replace an existing output file.")
@click.option("--progress/--no-progress", default=None, help="Progress bar (default: on in a terminal).")
@click.option("--checkpoint-every", type=click.IntRange(min=1), default=None,
              help="Micro model: write OUT.ckpt.npz every N steps (and on Ctrl-C).")
@click.option("--resume", is_flag=True, help="Micro model: continue from OUT.ckpt.npz if it exists.")
@click.option("--policy", "policy_file", type=click.Path(exists=True, dir_okay=False), default=None,
              help="Run the robots under this control policy (JSON from 'adrswarm policy').")
@_fail_on_scenario_error
def run_cmd(scenario, model, out, seed, param, options, overwrite, progress, checkpoint_every, resume, policy_file):
    """Run MODEL on SCENARIO (a TOML file or a built-in name such as 'pollination').

    Ctrl-C during a micro run saves the outputs so far to OUT (and the checkpoint, with
    --checkpoint-every or --resume); rerun with --resume to finish it. With --policy, the
    motion, switching and sensing settings come from a policy file, so a micro run executes
    exactly what the robots were sent.
    """
    from adrswarm.result import save_result
    from adrswarm.simulate import simulate

    out = Path(out)
    if out.exists() and not (overwrite or resume):
        raise click.ClickException(f"{out} exists; pass --overwrite to replace it")
    sc = scenario_from_arg(scenario, param)
    if policy_file is not None:
        from adrswarm.policy import PolicyError, apply_policy, load_policy

        try:
            sc = apply_policy(sc, load_policy(policy_file))
        except PolicyError as exc:
            raise click.ClickException(str(exc)) from None
    opts = parse_assignments(options, "--option")
    if progress is None:
        progress = sys.stderr.isatty()
    control = {}
    checkpoint = out.with_name(out.name + ".ckpt.npz")
    if model == "micro":
        # The checkpoint path is always given so that Ctrl-C leaves a state to --resume from.
        control = {"checkpoint": checkpoint, "checkpoint_every": checkpoint_every, "resume": resume}
    elif checkpoint_every is not None or resume:
        raise click.UsageError("--checkpoint-every and --resume apply to --model micro only")
    start = time.perf_counter()
    try:
        result = simulate(sc, model=model, seed=seed, progress=progress, **control, **opts)
    except KeyboardInterrupt as exc:
        partial = getattr(exc, "result", None)
        if partial is None:
            raise
        save_result(partial, out, overwrite=True)
        last = float(partial["time"][-1]) if partial.sizes["time"] else float("nan")
        click.echo(f"interrupted: outputs up to t = {last:g} saved to {out}; "
                   f"finish with --resume (checkpoint {checkpoint})", err=True)
        sys.exit(130)
    wall = time.perf_counter() - start
    if control and checkpoint.exists():
        checkpoint.unlink()
    result.attrs["command"] = " ".join(sys.argv)
    save_result(result, out, overwrite=overwrite or resume)
    record = {
        "command": sys.argv,
        "model": model,
        "seed": seed,
        "options": opts,
        "scenario_hash": sc.hash,
        "wall_time_s": wall,
        "versions": result.attrs.get("adrswarm_version"),
    }
    out.with_suffix(out.suffix + ".json").write_text(json.dumps(record, indent=2))
    masses = result["mass"].isel(time=-1)
    summary = ", ".join(f"{s}={float(masses.sel(species=s)):.4g}" for s in result["species"].values)
    click.echo(f"{model} run of {sc.name!r} finished in {wall:.2f} s -> {out}\nfinal masses: {summary}")


@click.command("validate")
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=False))
def validate_cmd(files):
    """Check scenario FILES; print every problem and exit 1 if any file is invalid."""
    from adrswarm.scenario import ScenarioError, load_scenario

    bad = 0
    for path in files:
        try:
            sc = load_scenario(path)
        except ScenarioError as exc:
            bad += 1
            click.echo(str(exc), err=True)
        else:
            click.echo(f"{path}: valid\n{sc.summary()}")
    sys.exit(1 if bad else 0)


@click.command("info")
def info_cmd():
    """Print versions, threads and numba settings."""
    from adrswarm.info import environment_report

    click.echo(environment_report())


@click.command("compare")
@click.argument("a", type=click.Path(exists=True, dir_okay=False))
@click.argument("b", type=click.Path(exists=True, dir_okay=False))
@click.option("--species", "-s", multiple=True, help="Species to report (default: all).")
def compare_cmd(a, b, species):
    """Compare Result A against reference B: eps per species at the last common time."""
    from adrswarm.compare import compare
    from adrswarm.result import load_result

    cmp = compare(load_result(a), load_result(b))
    names = list(species) or list(cmp["species"].values)
    last = cmp.isel(time=-1)
    click.echo(f"t = {float(last['time']):g}: species, eps, rel_l1, mass_rel_diff")
    for s in names:
        row = last.sel(species=s)
        click.echo(f"  {s:>6}  {float(row['eps']):.4e}  {float(row['rel_l1']):.4e}  {float(row['mass_rel_diff']):+.4e}")


if __name__ == "__main__":
    main()
