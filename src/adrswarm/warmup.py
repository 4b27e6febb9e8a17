"""Compile the numba kernels ahead of the first real run, in parallel processes.

numba compiles a kernel the first time it is called with a new type signature and caches the
machine code on disk (in a directory keyed by the kernels' sources: :func:`adrswarm._jit.cache_dir`). A user's first
``adrswarm run`` pays that compilation; so does every process of a test suite or a Dask cluster
that starts before the cache holds the kernel. :func:`warm_up` runs each scenario through each
model for a few steps in a few processes (``workers`` at a time), so that the kernels a run of
those scenarios calls are compiled once and every later process loads them from the cache.

A case's run is the scenario's own, cut to ``WARM_STEPS`` steps with one output time at the end:
the robot count and the grid stay as they are, because they choose between serial and parallel
kernels. Its Result is discarded.
"""

from __future__ import annotations

import logging
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field

__all__ = ["WarmCase", "warm_cases", "warm_up", "WARM_STEPS"]

log = logging.getLogger(__name__)

Outcome = tuple[str, float, str | None]  # (label, seconds, why it was skipped or None)

#: steps each warm-up run takes (enough to pass through every phase of a step loop)
WARM_STEPS = 3

#: (model, options) a scenario is warmed with: the micro model with both encounter rules, the
#: finite-volume macro model with its default and its flux scheme, and the paper's SPH
VARIANTS = (
    ("micro", {"encounter": "shortcut"}),
    ("micro", {"encounter": "policy"}),
    ("macro", {}),
    ("macro", {"fv": {"advection": "flux"}}),
    ("macro", {"method": "sph"}),
)


@dataclass(frozen=True)
class WarmCase:
    """One scenario (a built-in name or a TOML path) through one model with ``options``."""

    scenario: str
    model: str
    options: dict = field(default_factory=dict)

    @property
    def label(self) -> str:
        extra = ",".join(f"{k}={v}" for k, v in self.options.items())
        return f"{self.scenario} {self.model}" + (f" ({extra})" if extra else "")


def warm_cases(scenarios: list[str]) -> list[WarmCase]:
    """Every variant of :data:`VARIANTS` for each scenario."""
    return [WarmCase(name, model, dict(options)) for name in scenarios for model, options in VARIANTS]


def _shortened(scenario):
    """``scenario`` cut to :data:`WARM_STEPS` steps, output at the start and the end only."""
    dt = scenario.time.dt
    t_end = WARM_STEPS * dt
    return scenario.replace(time={"dt": dt, "t_end": t_end, "output_times": [0.0, t_end]})


def _run_case(case: WarmCase) -> Outcome:
    """Run one case; returns its label, seconds taken and why it was skipped (None: it ran)."""
    from adrswarm.scenario import ScenarioError
    from adrswarm.scenarios import scenario_from_arg
    from adrswarm.simulate import check, simulate

    start = time.perf_counter()
    try:  # a scenario this model cannot run (or that cannot be read) has nothing to compile
        scenario = _shortened(scenario_from_arg(case.scenario))
        problems = check(scenario, case.model, **case.options)
        if problems:
            return case.label, time.perf_counter() - start, problems[0]
        simulate(scenario, case.model, seed=0, **case.options)
    except ScenarioError as exc:
        return case.label, time.perf_counter() - start, exc.problems[0]
    return case.label, time.perf_counter() - start, None


def _run_group(cases: list[WarmCase]) -> list[Outcome]:
    """Run cases one after the other in this process: the variants of one model share most
    kernels, which the first compiles and the others then find in memory."""
    return [_run_case(case) for case in cases]


def _groups(cases: list[WarmCase]) -> list[list[list[WarmCase]]]:
    """The cases in two phases of groups, each group run in one process: first the first
    scenario's cases, one group per model (they compile the kernels every scenario shares); then
    one group per other scenario and model, which compile only their own specialisations."""
    phases: list[dict[tuple[str, str], list[WarmCase]]] = [{}, {}]
    first = cases[0].scenario if cases else None
    for case in cases:
        phase = 0 if case.scenario == first else 1
        phases[phase].setdefault((case.scenario if phase else "", case.model), []).append(case)
    return [list(groups.values()) for groups in phases if groups]


def warm_up(scenarios: list[str], workers: int | None = None, progress: bool = False) -> list[Outcome]:
    """Compile the kernels that ``scenarios`` use in every model, in processes of their own
    (``workers`` at once, default the number of cores; see :func:`_groups`); returns
    ``(label, seconds, skipped reason or None)`` per case."""
    import multiprocessing

    from adrswarm.progress import progress_bar

    phases = _groups(warm_cases(scenarios))
    workers = max(1, workers or os.cpu_count() or 1)
    out = []
    # Fresh "spawn" processes: a forked child of a process whose numba threads already run
    # would be unsafe, and each group should compile for itself.
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        with progress_bar(progress, total=sum(map(len, phases)), desc="warm-up", unit="group") as bar:
            for groups in phases:
                for future in as_completed([pool.submit(_run_group, group) for group in groups]):
                    for label, seconds, skipped in future.result():
                        log.info("warm-up %s: %.1f s%s", label, seconds, f" (skipped: {skipped})" if skipped else "")
                        out.append((label, seconds, skipped))
                    bar.update(1)
    return sorted(out)


#: model -> the modules holding its compiled kernels (and the lower ones they call)
KERNEL_MODULES = {
    "micro": ("adrswarm.micro.compiled", "adrswarm.micro.interactions", "adrswarm.micro.random", "adrswarm.neighbors"),
    "macro": ("adrswarm.macro.fv.compiled", "adrswarm.macro.sph.compiled"),
}


def cached_kernels() -> dict[str, tuple[int, int]]:
    """Per model, ``(kernels with valid machine code in numba's on-disk cache, kernels)``.

    A kernel counts as cached when numba's index for it exists and was written for the source
    file as it is now (numba keys the index by the file's modification time and size, and drops
    it when they change). Helpers that numba inlines into their callers are never cached on their
    own, so a warm cache shows fewer cached kernels than kernels."""
    import importlib

    from numba.core.registry import CPUDispatcher

    out = {}
    for model, names in KERNEL_MODULES.items():
        cached = total = 0
        for name in names:
            module = importlib.import_module(name)
            for value in vars(module).values():
                if not isinstance(value, CPUDispatcher) or value.__module__ != name:
                    continue
                total += 1
                cache = getattr(value, "_cache", None)
                index = getattr(cache, "_cache_file", None)
                try:
                    cached += bool(index is not None and index._load_index())
                except Exception:  # unreadable index: numba recompiles, so it is not cached
                    pass
        out[model] = (cached, total)
    return out


def cache_report() -> str:
    """One line per model for ``adrswarm info``: warm (kernels cached) or cold (the next run
    compiles; ``adrswarm warmup`` compiles ahead)."""
    from adrswarm._jit import cache_dir

    where = cache_dir()
    lines = [f"kernel cache          {where}"]
    for model, (cached, total) in cached_kernels().items():
        state = "warm" if cached else "cold: the first run compiles (adrswarm warmup compiles ahead)"
        lines.append(f"  {model:<6} kernels   {state} ({cached} of {total} cached)")
    return "\n".join(lines)
