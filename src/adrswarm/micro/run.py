r"""The micro-continuous model's driver: ``check`` and ``run`` (docs/model.md section 2).

Every robot moves by Euler-Maruyama (eq. (1)) and switches task by the unimolecular rule (2.3)
and one of the two encounter implementations of 2.4 (``encounter="policy"`` or ``"shortcut"``);
stationary elements (flowers) sit in a cell list built once. Elements are binned onto the output
grid at the output times (2.2). The same seed gives bit-identical Results whatever the number of
threads (counter-based random numbers, a fixed conflict rule: see :mod:`adrswarm.micro.compiled`).

Long runs: a progress bar, checkpoints every ``checkpoint_every`` steps to ``checkpoint`` (npz),
``resume=True`` to continue from it to the same Result as an uninterrupted run, and Ctrl-C or
SIGTERM, which stop at the next step boundary, write the checkpoint (if one is configured) and
raise :class:`RunInterrupted` carrying the Result of the outputs written so far.
"""

from __future__ import annotations

import json
import logging
import secrets
import signal
import threading
import time as _time
import warnings
from pathlib import Path

import numba
import numpy as np
import xarray as xr
from numba.core.errors import NumbaPerformanceWarning

from adrswarm._jit import get_threads, set_threads
from adrswarm.micro import compiled as K
from adrswarm.micro import interactions, tracks
from adrswarm.micro.plan import Plan, make_plan
from adrswarm.micro.random import seed_key
from adrswarm.micro.state import (
    MicroState,
    StationaryElements,
    build_cells,
    grid_arrays,
    initial_state,
    load_checkpoint,
    save_checkpoint,
    verify_checkpoint,
)
from adrswarm.options.micro import MicroOptions
from adrswarm.progress import progress_bar
from adrswarm.result import left_variable, make_result
from adrswarm.scenario import ScenarioError

__all__ = ["check", "run", "Simulation", "RunInterrupted", "CONFLICT_RULE"]

CONFLICT_RULE = (
    "robots' choices are applied in increasing robot index; a robot whose chosen stationary element "
    "was changed earlier in the step sees its new species and fires the matching reaction with "
    "probability min(1, k_new / k_chosen), else does not react (exact when k_new <= k_chosen, as for "
    "equal rates; the rule saturates when k_new > k_chosen, where a fresh draw would fire more often)"
)
log = logging.getLogger(__name__)
_ROBOT_STEPS_PER_CALL = 1 << 22  # bounds the time between progress updates and Ctrl-C checks
_PARALLEL_FROM = 20_000  # fewer robots run serially: waking threads every step costs more


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM during a micro run; ``result`` holds the outputs written so far (a valid Result)."""

    def __init__(self, result: xr.Dataset, checkpoint: str | None):
        super().__init__("micro run interrupted" + (f"; checkpoint written to {checkpoint}" if checkpoint else ""))
        self.result = result
        self.checkpoint = checkpoint


#: The signals that stop a run at the next step boundary with its partial Result and checkpoint:
#: Ctrl-C, and what a batch scheduler or ``docker stop`` sends.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class _Interrupt:
    """Turns :data:`STOP_SIGNALS` into a flag checked between kernel calls (main thread only)."""

    def __init__(self):
        self.hit = False
        self._old = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._old = {sig: signal.signal(sig, self._handle) for sig in STOP_SIGNALS}
        return self

    def _handle(self, signum, frame):
        self.hit = True

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)


def _probability_error(scenario, plan: Plan, state: MicroState, err, err_value) -> ScenarioError:
    i, step = int(err[1]), int(err[2])
    species = scenario.species_names[int(state.spc[i])]
    fix = "reduce time.dt" + (" or increase the option r_e" if not plan.shortcut else "")
    return ScenarioError(
        [
            f"at t = {step * plan.dt:g}, robot {i} ({species}) has a total reaction probability of "
            f"{float(err_value[0]):.3g} > 1 in one step (its candidate reactants are too many or too "
            f"close); the step is too coarse: {fix}"
        ]
    )


class Simulation:
    """A micro run's compiled arrays and mutable state; ``advance(n)`` runs n steps.

    ``run`` drives it; tests and diagnostics use it to read positions (``state.pos``) directly.
    """

    def __init__(
        self,
        scenario,
        options: MicroOptions,
        seed: int,
        state: MicroState | None = None,
        plan: Plan | None = None,
        stationary: StationaryElements | None = None,
    ):
        self.scenario = scenario
        self.options = options
        self.seed = int(seed)
        self.plan = make_plan(scenario, options) if plan is None else plan
        self.state = initial_state(scenario, self.plan, self.seed, stationary) if state is None else state
        self.key = seed_key(self.seed)
        self.cells = build_cells(self.state, self.plan)
        self.grid = grid_arrays(scenario.grid)
        self.errors = K.Errors(code=np.zeros(3, dtype=np.int64), value=np.zeros(1))
        n = len(self.state.pos)
        self.pairs = None if self.plan.pairs is None else interactions.pair_arguments(self.plan.pairs, self.plan, n)
        self.parallel = n >= _PARALLEL_FROM and (options.threads or get_threads()) > 1

    def advance(self, n_steps: int) -> None:
        """Run ``n_steps`` steps from ``state.step``; raises ScenarioError on a probability > 1.
        With a D that varies in time, one step per call, its sigma set before each."""
        if self.plan.noise:
            for _ in range(int(n_steps)):
                self.plan.set_noise(self.state.step)
                self._advance(1)
            return
        self._advance(n_steps)

    def _advance(self, n_steps: int) -> None:
        st, plan = self.state, self.plan
        settings = K.Settings(any_periodic=plan.any_periodic, chunk=self.options.chunk, parallel=self.parallel)
        with warnings.catch_warnings():
            # The serial robot phase is compiled with parallel=True on purpose (it is faster so)
            # and numba warns, at compile time only, that it found nothing to parallelize.
            warnings.simplefilter("ignore", NumbaPerformanceWarning)
            arguments = (
                st.step,
                int(n_steps),
                self.key,
                K.Robots(pos=st.pos, spc=st.spc, status=st.status, choice=st.choice, target=st.target),
                K.Stationary(sspc=st.sspc, spos=st.spos),
                plan.motion,
                plan.fields,
                plan.reactions,
                plan.uni,
                plan.rates,
                plan.outcome,
                self.cells,
                plan.box,
                plan.walls,
                self.grid,
                st.created,
                settings,
                self.errors,
                plan.uni if plan.static_unimolecular else None,
                plan.motion.sigma if plan.shortcut else None,
                *(self.pairs or (None, None)),
            )
            st.conflicts += K.advance(*arguments)
        if self.errors.code[0] != 0:
            raise _probability_error(self.scenario, plan, st, self.errors.code, self.errors.value)
        st.step += int(n_steps)

    def bin(self) -> tuple[np.ndarray, np.ndarray]:
        """Elements per species and output cell, int64 [n_s, n_cells] (created products included),
        and elements that left through open sides, int64 [n_s]."""
        st = self.state
        counts = np.zeros((self.plan.n_species, self.scenario.grid.n_cells), dtype=np.int64)
        left = np.zeros(self.plan.n_species, dtype=np.int64)
        K.bin_elements(st.pos, st.spc, st.status, st.sspc, st.spos, self.grid, counts, left)
        return counts + st.created, left


def _thread_problems(options: MicroOptions) -> list[str]:
    max_threads = numba.config.NUMBA_NUM_THREADS
    if options.threads is not None and options.threads > max_threads:
        return [f"option threads must be in [1, {max_threads}] on this machine, got {options.threads}"]
    return []


def _n_robots(scenario) -> int:
    counts = scenario.initial_counts().reshape(len(scenario.species), -1)
    return int(counts[[s.mobile for s in scenario.species]].sum())


def _option_problems(scenario, options: MicroOptions) -> list[str]:
    problems = _thread_problems(options)
    if options.track:
        problems += tracks.track_problems(options.track, _n_robots(scenario))
    return problems


def check(scenario, options: MicroOptions) -> list[str]:
    """Every reason the micro model cannot run ``scenario`` with ``options`` (empty: it can)."""
    problems = _option_problems(scenario, options)
    try:
        make_plan(scenario, options)
    except ScenarioError as exc:
        problems += exc.problems
    return problems


def run(
    scenario,
    *,
    seed: int | None = None,
    progress: bool = False,
    options: MicroOptions,
    checkpoint: str | Path | None = None,
    checkpoint_every: int | None = None,
    resume: bool = False,
    stationary: StationaryElements | None = None,
    keep_stationary: bool = False,
) -> xr.Dataset:
    """Simulate every element of ``scenario`` and return the Result.

    seed : int or None (a fresh seed is drawn and recorded in the Result's ``seed`` attribute).
    checkpoint : npz path for checkpoints; checkpoint_every : steps between checkpoints (needs
        ``checkpoint``); resume : continue from ``checkpoint`` if it exists (it must come from
        the same scenario, options and seed), else start afresh.
    stationary : start from these stationary elements instead of drawing them (they must bin to
        the scenario's initial counts; see :func:`adrswarm.micro.state.initial_state`).
    keep_stationary : add the final stationary elements to the Result, ``stationary_position
        (element, axis)`` [length] and ``stationary_species(element)`` (index into ``species``),
        so that a later flight can start from them (:mod:`adrswarm.flight_state`).
    Extra Result content: ``left(time, species)`` the mass of the elements that left through open
    sides by each output time, ``count_left`` their number (they are frozen there and no longer
    interact; ``mass`` and ``count`` cover the elements inside); attrs
    ``captured_gaussian_fraction``, ``conflicts``, ``conflict_rule``; with the option ``track``,
    the tracks of :mod:`adrswarm.micro.tracks` (``positions``, ``robot_species``).
    """
    if checkpoint_every is not None and (checkpoint is None or int(checkpoint_every) < 1):
        raise ValueError(
            f"checkpoint_every must be a positive number of steps with a checkpoint path, got "
            f"{checkpoint_every!r} (checkpoint={checkpoint!r})"
        )
    if resume and checkpoint is None:
        raise ValueError("resume=True needs a checkpoint path")
    problems = _option_problems(scenario, options)
    if problems:
        raise ScenarioError(problems)
    plan = make_plan(scenario, options)  # every scenario problem is reported before any work
    times = scenario.output_times()
    out_steps = np.rint(times / scenario.time.dt).astype(np.int64)
    n_steps = scenario.time.n_steps

    state, out_counts, out_left, out_pos, out_spc = None, [], [], [], []
    if resume and Path(checkpoint).exists():
        state, saved, meta = load_checkpoint(checkpoint)
        seed = meta.get("seed") if seed is None else seed
        expect = {"scenario_hash": scenario.hash, "options": options.model_dump(), "seed": seed}
        verify_checkpoint(
            checkpoint, state, saved, meta, expect=expect, plan=plan, scenario=scenario, out_steps=out_steps
        )
        log.info("resuming from checkpoint %s at step %d of %d", checkpoint, state.step, int(out_steps[-1]))
        out_counts, out_left = list(saved["counts"]), list(saved["left"])
        out_pos, out_spc = list(saved.get("track_pos", [])), list(saved.get("track_spc", []))
    seed = secrets.randbits(63) if seed is None else int(seed)
    meta = {"scenario_hash": scenario.hash, "options": options.model_dump(), "seed": seed}
    sim = Simulation(scenario, options, seed, state, plan=plan, stationary=stationary)
    state = sim.state
    n_s, n_cells = sim.plan.n_species, scenario.grid.n_cells
    per_call = max(1, _ROBOT_STEPS_PER_CALL // max(1, len(state.pos)))
    tracked = tracks.chosen_robots(len(state.pos), options.track or 0, seed)

    def bin_now():
        counts, left = sim.bin()
        out_counts.append(counts)
        out_left.append(left)
        if len(tracked):
            where, species = tracks.snapshot(state.pos, state.spc, state.status, tracked)
            out_pos.append(where)
            out_spc.append(species)

    def outputs():
        out = {"counts": np.array(out_counts).reshape(-1, n_s, n_cells), "left": np.array(out_left).reshape(-1, n_s)}
        if len(tracked):
            out["track_pos"] = np.array(out_pos).reshape(-1, len(tracked), scenario.dim)
            out["track_spc"] = np.array(out_spc, dtype=np.int8).reshape(-1, len(tracked))
        return out

    def result(wall):
        ds = _make(scenario, sim.plan, options, seed, times[: len(out_counts)], outputs(), state, wall, tracked)
        return _with_stationary(ds, state, scenario.dim) if keep_stationary else ds

    threads_before = get_threads()
    if options.threads is not None:
        set_threads(options.threads)
    start = _time.perf_counter()
    try:
        bar_options = {"initial": state.step, "leave": False}
        with _Interrupt() as interrupt, progress_bar(progress, n_steps, "micro", **bar_options) as bar:
            k_out = len(out_counts)
            every = None if checkpoint_every is None else int(checkpoint_every)
            next_ckpt = None if every is None else (state.step // every + 1) * every
            while k_out < len(times):
                stop = min(out_steps[k_out], state.step + per_call)
                if next_ckpt is not None:
                    stop = min(stop, next_ckpt)
                if stop > state.step:
                    n = int(stop - state.step)
                    sim.advance(n)
                    bar.update(n)
                while k_out < len(times) and out_steps[k_out] == state.step:
                    bin_now()
                    k_out += 1
                if next_ckpt is not None and state.step >= next_ckpt:
                    save_checkpoint(checkpoint, state, outputs(), meta)
                    log.debug("checkpoint at step %d -> %s", state.step, checkpoint)
                    next_ckpt += every
                if interrupt.hit:
                    if checkpoint is not None:
                        save_checkpoint(checkpoint, state, outputs(), meta)
                    partial = result(_time.perf_counter() - start)
                    partial.attrs["complete"] = 0  # readers warn: the outputs stop at the interrupt
                    raise RunInterrupted(partial, checkpoint and str(checkpoint))
    finally:
        if options.threads is not None:
            set_threads(threads_before)
    return result(_time.perf_counter() - start)


def _with_stationary(ds: xr.Dataset, state: MicroState, d: int) -> xr.Dataset:
    """``ds`` with the stationary elements that still exist (consumed ones dropped) at its last time."""
    keep = state.sspc >= 0
    ds["stationary_position"] = xr.DataArray(
        state.spos[keep],
        dims=("element", "axis"),
        attrs={
            "long_name": "position of each stationary element at the last output time",
            "units": ds["x"].attrs["units"],
        },
    )
    ds["stationary_species"] = xr.DataArray(
        state.sspc[keep],
        dims=("element",),
        attrs={
            "long_name": "species of each stationary element at the last output time (index into species)",
            "units": "1",
        },
    )
    return ds


def _make(scenario, plan: Plan, options, seed, times, outputs, state, wall, tracked) -> xr.Dataset:
    counts = outputs["counts"]
    n_t, n_s = counts.shape[0], plan.n_species
    m, vc = plan.mass, scenario.grid.cell_volume
    count = counts.sum(axis=2)
    concentration = (counts * (m / vc)).reshape((n_t, n_s) + scenario.grid.shape)
    count_left = xr.DataArray(
        outputs["left"],
        dims=("time", "species"),
        attrs={"long_name": "elements that left through open boundaries (frozen, no longer interacting)", "units": "1"},
    )
    return make_result(
        scenario,
        "micro",
        times,
        concentration,
        count * m,
        count=count,
        options=options.model_dump(),
        seed=seed,
        wall_time=wall,
        extra_vars={
            "left": left_variable(outputs["left"] * m),
            "count_left": count_left,
            **(
                tracks.track_variables(scenario, tracked, outputs["track_pos"], outputs["track_spc"])
                if len(tracked)
                else {}
            ),
        },
        attrs={
            "captured_gaussian_fraction": float(plan.captured),
            "encounter": options.encounter,
            "sensing_radius": json.dumps(list(plan.r_e)),
            "conflict_rule": CONFLICT_RULE + ("; " + interactions.PAIR_RULE if plan.pairs is not None else ""),
            "conflicts": int(state.conflicts),
            "n_robots": int(len(state.pos)),
            "n_stationary": int(len(state.spos)),
            "steps_run": int(state.step),
        },
    )
