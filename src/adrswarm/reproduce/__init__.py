r"""Reproduce the paper's results with one command: ``adrswarm reproduce {fig2,...,all} --out DIR``.

Steps (one module each): ``fig2``, ``fig3`` (:mod:`.fields`), ``fig4`` (:mod:`.accuracy`), ``fig5``
(:mod:`.cost`), ``fig6`` (:mod:`.efficiency`), ``variability``, ``sensitivity``. Every step
declares its runs; all runs of the requested steps are executed once (shared between steps, in a
process pool, cached on disk in ``DIR/results``), then each step analyses them into a section
(figures in ``DIR/figures``, tables in ``DIR/sections/<id>.json``), and ``DIR/reproduction.md``
is written from the sections. Timings (Fig. 5) run last and alone.
"""

from __future__ import annotations

import json
import platform
import sys
import time
from pathlib import Path

from adrswarm.atomic import write_text

__all__ = ["reproduce", "STEPS"]

#: step -> (module, runs function, analyse function)
STEPS = {
    "fig2": ("fields", "runs", "analyse_fig2"),
    "fig3": ("fields", "runs", "analyse_fig3"),
    "fig4": ("accuracy", "runs", "analyse"),
    "fig5": ("cost", "runs", "measure_and_analyse"),
    "fig6": ("efficiency", "runs", "analyse"),
    "variability": ("variability", "runs", "analyse"),
    "sensitivity": ("sensitivity", "runs", "analyse"),
}
#: Steps whose analysis times code: they run after everything else, with no pool alive.
_TIMING = ("fig5",)


def _step(name: str):
    from adrswarm.reproduce import accuracy, cost, efficiency, fields, sensitivity, variability

    modules = {
        "fields": fields,
        "accuracy": accuracy,
        "cost": cost,
        "efficiency": efficiency,
        "variability": variability,
        "sensitivity": sensitivity,
    }
    module, runs, analyse = STEPS[name]
    return getattr(modules[module], runs), getattr(modules[module], analyse)


def reproduce(
    targets: list[str],
    out: str | Path,
    *,
    quick: bool = False,
    workers: int | None = None,
    progress: bool = True,
    docs: str | Path | None = None,
    command: str | None = None,
    stand_in: dict[str, str] | None = None,
    scheduler: str | None = None,
) -> tuple[Path, dict[str, str]]:
    """Run the steps ``targets`` (names of :data:`STEPS`, or ``["all"]``) into ``out``.

    Returns the report's path and ``{step: error}`` for steps that could not complete. With
    ``docs``, the report and its figures are also written to ``docs/reproduction.md`` and
    ``docs/figures``. ``scheduler``: a Dask scheduler address for the simulations (default: a
    LocalCluster of ``workers`` processes). ``stand_in`` (development only) maps a model to the one run in its place,
    e.g. ``{"micro": "wellmixed"}``; the report's header then says its numbers are not the models'.
    """
    from adrswarm._version import __version__
    from adrswarm.reproduce.common import Context, MissingRun
    from adrswarm.reproduce.plan import plan_for
    from adrswarm.reproduce.report import load_sections, write_report
    from adrswarm.reproduce.runs import execute

    names = list(STEPS) if "all" in targets else list(dict.fromkeys(targets))
    unknown = [n for n in names if n not in STEPS]
    if unknown:
        raise ValueError(f"unknown steps {unknown}; choose from {', '.join(STEPS)} or all")
    plan = plan_for(quick)
    if workers is not None:
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        plan = plan.with_(workers=workers)
    out = Path(out)
    ctx = Context(out=out, plan=plan, progress=progress, stand_in=dict(stand_in or {}))
    for d in (ctx.results, ctx.figures, ctx.sections):
        d.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    runs = [r for n in names for r in _step(n)[0](plan)]
    _say(progress, f"[reproduce] {len(names)} steps, {len({r.key for r in runs})} distinct runs, plan '{plan.name}'")
    keys = {r.key for r in runs}
    reused = sum((ctx.results / f"{k}.nc").exists() for k in keys)
    ctx.paths = execute(
        runs,
        ctx.results,
        workers=plan.workers,
        progress=progress,
        failures=ctx.failures,
        stand_in=stand_in,
        scheduler=scheduler,
    )
    sim_wall = time.perf_counter() - start
    failed: dict[str, str] = {}
    ordered = [n for n in names if n not in _TIMING] + [n for n in names if n in _TIMING]
    for n in ordered:
        _say(progress, f"[reproduce] analysing {n}")
        t0 = time.perf_counter()
        try:
            section = _step(n)[1](ctx)
        except MissingRun as exc:  # a run it needs failed
            failed[n] = str(exc)
            _say(progress, f"[reproduce] {n} failed: {failed[n]}")
            continue
        except Exception as exc:  # one broken step must not lose the others' report
            failed[n] = f"{type(exc).__name__}: {exc}"
            _say(progress, f"[reproduce] {n} failed: {failed[n]}")
            continue
        section.wall_s = time.perf_counter() - t0
        write_text(ctx.sections / f"{n}.json", section.to_json())
    total = time.perf_counter() - start
    header = {
        "command": command or f"adrswarm reproduce {' '.join(targets)} --out {out}" + (" --quick" if quick else ""),
        "plan": f"{plan.name} ({plan.n_robots} robots, {plan.seeds} seeds per ensemble, {plan.workers} workers)",
        "steps this run": ", ".join(names),
        "wall time": f"{total:.0f} s in all, of which {sim_wall:.0f} s simulations in the pool "
        f"({len(keys)} runs, {reused} of them found already saved in {ctx.results} and reused)",
        "machine": f"{platform.machine()}, {_cores()} cores, Python {platform.python_version()}",
        "adrswarm": f"{__version__} ({_revision()})",
        "models": "micro, macro"
        if not stand_in
        else "STAND-INS, not the real models: " + ", ".join(f"{k} -> {v}" for k, v in stand_in.items()),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }
    sections = load_sections(ctx.sections)
    report = write_report(sections, out / "reproduction.md", header=header, figures_from=ctx.figures, failed=failed)
    if docs is not None:
        write_report(sections, Path(docs) / "reproduction.md", header=header, figures_from=ctx.figures, failed=failed)
    write_text(
        out / "reproduce.json",
        json.dumps({"argv": sys.argv, "header": header, "failed": failed, "run_failures": ctx.failures}, indent=2),
    )
    _say(progress, f"[reproduce] done in {total:.0f} s -> {report}")
    return report, failed


def _revision() -> str:
    """The git commit of the package source, if it is a checkout (provenance of the numbers);
    ``ADRSWARM_REVISION`` names it for a source tree exported from git (``git archive``)."""
    import os
    import subprocess

    if os.environ.get("ADRSWARM_REVISION"):
        return f"commit {os.environ['ADRSWARM_REVISION']} (exported tree)"
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=here, capture_output=True, text=True, timeout=10
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", "."],
            cwd=here.parent,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "not a git checkout"
    if not rev:
        return "not a git checkout"
    return f"commit {rev}" + (", with uncommitted changes" if dirty else "")


def _cores() -> int:
    import os

    return os.cpu_count() or 1


def _say(progress: bool, text: str) -> None:
    if progress:
        print(text, file=sys.stderr, flush=True)
