"""``adrswarm run``, ``validate``, ``info`` and ``compare``: run a model, check files, report."""

from __future__ import annotations

import json
import logging
import sys
import time
from pathlib import Path

import click

from adrswarm.cli.args import SEED, check_outputs, require_numbers
from adrswarm.cli.errors import common_options, describe, note, progress_enabled, say

__all__ = ["run_cmd", "validate_cmd", "info_cmd", "compare_cmd"]

log = logging.getLogger(__name__)


@click.command("run")
@click.argument("scenario")
@click.option("--model", "-m", type=click.Choice(["micro", "macro", "wellmixed"]), default="macro", show_default=True)
@click.option("--out", "-o", type=click.Path(dir_okay=False), required=True, help="Result file (NetCDF).")
@click.option("--seed", type=SEED, default=None, help="Random seed (micro model), 0 <= SEED < 2**63.")
@click.option("--param", "-p", multiple=True, help='Built-in scenario argument, KEY=VALUE (e.g. params="par2", k=3).')
@click.option("--option", "-O", "options", multiple=True, help='Model option, KEY=VALUE (e.g. encounter="policy").')
@click.option("--overwrite", is_flag=True, help="Replace an existing output file.")
@click.option("--progress/--no-progress", default=None, help="Progress bar (default: on in a terminal).")
@click.option(
    "--checkpoint-every",
    type=click.IntRange(min=1),
    default=None,
    help="Micro model: write OUT.ckpt.npz every N steps (and on Ctrl-C).",
)
@click.option("--resume", is_flag=True, help="Micro model: continue from OUT.ckpt.npz if it exists.")
@click.option(
    "--policy",
    "policy_file",
    type=click.Path(exists=True, dir_okay=False),
    default=None,
    help="Run the robots under this control policy (JSON from 'adrswarm policy').",
)
@click.option(
    "--track",
    type=click.IntRange(min=0),
    default=None,
    help="Micro model: record the positions and species of N robots (chosen by the seed) at every output.",
)
@click.option(
    "--allow-large",
    is_flag=True,
    help="Run even when the memory or step estimate exceeds this machine (refused by default).",
)
@click.option(
    "--force", is_flag=True, help="Run a --policy exported for another scenario (refused by default), with a warning."
)
@common_options
def run_cmd(
    scenario,
    model,
    out,
    seed,
    param,
    options,
    overwrite,
    progress,
    checkpoint_every,
    resume,
    policy_file,
    track,
    allow_large,
    force,
):
    """Run MODEL on SCENARIO (a TOML file or a built-in name such as 'pollination').

    Ctrl-C during a micro run saves the outputs so far to OUT (marked complete = 0) and the
    checkpoint OUT.ckpt.npz; rerun with --resume to finish it. With --policy, the motion,
    switching and sensing settings come from a policy file, so a micro run executes exactly
    what the robots were sent; a policy exported for another scenario (its recorded scenario
    hash differs) is refused unless --force. OUT.json records the command, options, versions
    and timing.
    """
    from adrswarm._jit import compile_notice
    from adrswarm.atomic import write_text
    from adrswarm.result import save_result
    from adrswarm.scenarios import parse_assignments, scenario_from_arg
    from adrswarm.simulate import simulate

    out = Path(out)
    record_path = out.with_name(out.name + ".json")
    checkpoint = out.with_name(out.name + ".ckpt.npz")
    if model != "micro" and (checkpoint_every is not None or resume):
        raise click.UsageError("--checkpoint-every and --resume apply to --model micro only")
    if model != "micro" and track is not None:
        raise click.UsageError("--track applies to --model micro only")
    # --resume may replace the output of the run it finishes; a record that an earlier run wrote
    # for a Result since deleted is a leftover, replaced with the new Result's.
    check_outputs(out, overwrite=overwrite or resume)
    check_outputs(record_path, overwrite=overwrite or resume or (not out.exists() and _is_record(record_path)))
    if model == "micro":
        check_outputs(checkpoint, overwrite=True)
    sc = scenario_from_arg(scenario, param)
    if policy_file is not None:
        from adrswarm.policy import apply_policy, load_policy

        policy = load_policy(policy_file)
        flown = apply_policy(sc, policy)
        _check_policy_scenario(policy, sc, policy_file, force)
        sc = flown
    opts = parse_assignments(options, "--option")
    if track is not None:
        opts["track"] = track
    progress = progress_enabled(progress)
    # The checkpoint path is always given to the micro model so that Ctrl-C leaves a state to
    # --resume from.
    control = {}
    if model == "micro":
        control = {"checkpoint": checkpoint, "checkpoint_every": checkpoint_every, "resume": resume}
    log.info("running %s on scenario %r (hash %s), seed %s, options %s", model, sc.name, sc.hash, seed, opts)
    start = time.perf_counter()
    try:
        with compile_notice(note):  # the first run after an install is mostly numba compiling
            result = simulate(sc, model=model, seed=seed, progress=progress, allow_large=allow_large, **control, **opts)
    except KeyboardInterrupt as exc:
        partial = getattr(exc, "result", None)
        if partial is None:
            raise
        save_result(partial, out, overwrite=True)
        last = float(partial["time"][-1]) if partial.sizes["time"] else float("nan")
        click.echo(
            f"interrupted: outputs up to t = {last:g} saved to {out} (complete = 0); "
            f"finish with --resume (checkpoint {checkpoint})",
            err=True,
        )
        sys.exit(130)
    wall = time.perf_counter() - start
    if control and checkpoint.exists():
        checkpoint.unlink()
        log.debug("checkpoint %s removed: the run is complete", checkpoint)
    result.attrs["command"] = " ".join(sys.argv)
    save_result(result, out, overwrite=overwrite or resume)
    record = {
        "command": sys.argv,
        "model": model,
        "seed": result.attrs.get("seed", seed),
        "options": opts,
        "scenario_hash": sc.hash,
        "wall_time_s": wall,
        "versions": result.attrs.get("adrswarm_version"),
    }
    write_text(record_path, json.dumps(record, indent=2, default=str) + "\n")
    log.info("saved %s and %s", out, record_path)
    masses = result["mass"].isel(time=-1)
    summary = ", ".join(f"{s}={float(masses.sel(species=s)):.4g}" for s in result["species"].values)
    say(f"{model} run of {sc.name!r} finished in {wall:.2f} s -> {out}\nfinal masses: {summary}")


def _is_record(path: Path) -> bool:
    """True when ``path`` is a run record as ``run`` writes it (OUT.json), not a file of the user's."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return isinstance(data, dict) and {"command", "model", "scenario_hash"} <= data.keys()


def _check_policy_scenario(policy, sc, path, force: bool) -> None:
    """Refuse (or with ``force`` warn about) a policy whose recorded scenario hash is not ``sc``'s."""
    from adrswarm.policy import PolicyError

    if policy.scenario_hash == sc.hash:
        return
    what = (
        f"{path} was exported for scenario {policy.scenario!r} (hash {policy.scenario_hash[:12]}), not for "
        f"this one ({sc.name!r}, hash {sc.hash[:12]})"
    )
    if not force:
        raise PolicyError([f"{what}; export it again with 'adrswarm policy' or pass --force to run it anyway"])
    log.warning("%s; running it anyway (--force)", what)


@click.command("validate")
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=False))
@common_options
def validate_cmd(files):
    """Check scenario FILES (TOML files or built-in names); print every problem, one line each as
    FILE: PROBLEM, and exit 1 if any is invalid."""
    from adrswarm.scenario import ScenarioError
    from adrswarm.scenarios import scenario_from_arg

    bad = 0
    for path in files:
        try:
            sc = scenario_from_arg(path, ())
        except ScenarioError as exc:
            bad += 1
            for problem in exc.problems:
                click.echo(f"{path}: {problem}", err=True)
        except (OSError, UnicodeError) as exc:  # unreadable: one line, and the other files still checked
            bad += 1
            click.echo(f"{path}: {describe(exc)}", err=True)
        else:
            say(f"{path}: valid\n{sc.summary()}")
    sys.exit(1 if bad else 0)


@click.command("info")
@common_options
def info_cmd():
    """Print versions, threads, numba settings and whether the kernel cache is warm."""
    from adrswarm.info import environment_report
    from adrswarm.warmup import cache_report

    click.echo(environment_report())
    click.echo(cache_report())


@click.command("compare")
@click.argument("a", type=click.Path(exists=True, dir_okay=False))
@click.argument("b", type=click.Path(exists=True, dir_okay=False))
@click.option("--species", "-s", multiple=True, help="Species to report (default: all).")
@common_options
def compare_cmd(a, b, species):
    """Compare Result A against reference B: eps per species at the last common time.

    A Result saved from an interrupted run (complete = 0) is compared with a warning.
    """
    from adrswarm.compare import compare
    from adrswarm.result import load_result

    results = [load_result(a), load_result(b)]
    for path, ds in zip((a, b), results):
        require_numbers(ds, path)
    cmp = compare(*results)
    common = [str(s) for s in cmp["species"].values]
    unknown = [s for s in species if s not in common]
    if unknown:
        raise click.ClickException(
            f"--species {', '.join(unknown)}: not a species of both Results; they share {', '.join(common)}"
        )
    last = cmp.isel(time=-1)
    click.echo(f"t = {float(last['time']):g}: species, eps, rel_l1, mass_rel_diff")
    for s in list(species) or common:
        row = last.sel(species=s)
        click.echo(f"  {s:>6}  {float(row['eps']):.4e}  {float(row['rel_l1']):.4e}  {float(row['mass_rel_diff']):+.4e}")
