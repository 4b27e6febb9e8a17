r"""The micro model's state: every element as structure-of-arrays, its initial placement, and
checkpoints.

Memory per robot: ``pos`` 8 d bytes, ``spc`` 1, ``status`` 1, ``choice`` 4, ``target`` 4
(26 bytes in 2-D). Stationary elements (flowers) sit in a cell list of :mod:`adrswarm.neighbors`
built once, with each cell's 3^d-neighbourhood candidates listed contiguously
(:func:`adrswarm.micro.compiled.stencil_lists`), so a robot's search is one loop and robots far from every
reactant find an empty list.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from adrswarm.atomic import write_bytes
from adrswarm.environment.walls import resample_free
from adrswarm.micro.compiled import ACTIVE, CONSUMED, LEFT, OutputGrid, StationaryCells, place_uniform, stencil_lists
from adrswarm.micro.random import mix64, seed_key, step_key
from adrswarm.neighbors import CellList

__all__ = [
    "MicroState",
    "StationaryElements",
    "initial_state",
    "grid_arrays",
    "build_cells",
    "save_checkpoint",
    "load_checkpoint",
    "verify_checkpoint",
    "CheckpointError",
]

_PLACE_ROBOTS = -2
_PLACE_STATIC = -3
MAX_LIST_CELLS = 1 << 22  # bounds the cell list's memory (32 MB of starts) for tiny radii


@dataclass
class MicroState:
    """Mutable state of a run (shapes: n robots, n_st stationary elements, d axes).

    pos float64 [n, d]; spc int8 [n]; status uint8 [n]; choice, target int32 [n] (scratch);
    spos float64 [n_st, d]; sspc int8 [n_st]; created int64 [n_s, n_cells];
    step : the next step to run; conflicts : conflicts met so far (see :func:`adrswarm.micro.compiled.resolve`).
    """

    pos: np.ndarray
    spc: np.ndarray
    status: np.ndarray
    choice: np.ndarray
    target: np.ndarray
    spos: np.ndarray
    sspc: np.ndarray
    created: np.ndarray
    step: int = 0
    conflicts: int = 0


@dataclass(frozen=True)
class StationaryElements:
    """Given stationary elements to start a run from (each keeps its own position and species).

    position float64 [n_st, d] [length]; species int8 [n_st], each the index of a stationary
    species in ``scenario.species_names``. :func:`initial_state` places these instead of drawing
    the stationary elements, after checking that they bin to ``scenario.initial_counts()``.
    """

    position: np.ndarray
    species: np.ndarray


def grid_arrays(grid) -> OutputGrid:
    """The output grid as the kernels read it (:class:`~adrswarm.micro.compiled.OutputGrid`)."""
    return OutputGrid(
        lower=np.asarray(grid.lower, dtype=np.float64),
        spacing=np.asarray(grid.spacing, dtype=np.float64),
        cells=np.asarray(grid.cells, dtype=np.int64),
    )


def _place(counts: np.ndarray, grid_tuple, key) -> np.ndarray:
    pos = np.empty((int(counts.sum()), len(grid_tuple[2])))
    place_uniform(counts.astype(np.int64), grid_tuple, key, 0, pos)
    return pos


def _given_stationary(scenario, plan, counts: np.ndarray, given: StationaryElements) -> tuple[np.ndarray, np.ndarray]:
    """The given stationary elements as ``(spos, sspc)``, after checking they are the scenario's:
    finite positions inside the domain, stationary species codes, and per species and output
    cell exactly ``counts`` (the scenario's initial counts), so Result and scenario agree."""
    from adrswarm.micro.compiled import bin_elements
    from adrswarm.scenario import ScenarioError

    d = scenario.dim
    spos = np.ascontiguousarray(given.position, dtype=np.float64)
    sspc = np.ascontiguousarray(given.species, dtype=np.int8)
    if spos.ndim != 2 or spos.shape[1] != d or sspc.shape != (len(spos),):
        raise ScenarioError(
            [
                f"stationary elements: position must have shape [n, {d}] and species [n], got "
                f"{spos.shape} and {sspc.shape}"
            ]
        )
    lower, upper = np.asarray(scenario.domain.lower), np.asarray(scenario.domain.upper)
    if not np.isfinite(spos).all() or np.any(spos < lower) or np.any(spos > upper):
        raise ScenarioError(
            [f"stationary elements: every position must lie in the domain [{list(lower)}, {list(upper)}] and be finite"]
        )
    mobile = np.asarray(plan.mobile, dtype=bool)
    if len(sspc) and (sspc.min() < 0 or sspc.max() >= plan.n_species or mobile[sspc].any()):
        raise ScenarioError(
            [
                "stationary elements: every species code must be a stationary species of the scenario "
                f"({', '.join(n for n, m in zip(scenario.species_names, mobile) if not m)})"
            ]
        )
    binned = np.zeros_like(counts)
    bin_elements(
        np.zeros((0, d)),
        np.zeros(0, np.int8),
        np.zeros(0, np.uint8),
        sspc,
        spos,
        grid_arrays(scenario.grid),
        binned,
        np.zeros(plan.n_species, np.int64),
    )
    wrong = [
        name
        for s, name in enumerate(scenario.species_names)
        if not mobile[s] and not np.array_equal(binned[s], counts[s])
    ]
    if wrong:
        raise ScenarioError(
            [
                f"stationary elements: the counts per output cell of {', '.join(wrong)} differ from the "
                "scenario's initial conditions (start the run from the scenario made for these elements)"
            ]
        )
    return spos, sspc


def initial_state(scenario, plan, seed: int, stationary: StationaryElements | None = None) -> MicroState:
    """Place ``scenario.initial_counts()`` elements uniformly in their cells (docs/model.md 2.5).

    Robots come first by species then cell; each group draws from its own counter-based streams.
    stationary : given stationary elements to use instead of drawing them (a flight that carries
    on from an earlier one's flowers); they must bin to the scenario's initial counts.
    """
    counts = scenario.initial_counts().reshape(plan.n_species, -1)
    gt = grid_arrays(scenario.grid)
    key = seed_key(seed)
    robots = [s for s in range(plan.n_species) if plan.mobile[s]]
    statics = [s for s in range(plan.n_species) if not plan.mobile[s]]
    n = int(counts[robots].sum()) if robots else 0
    n_st = int(counts[statics].sum()) if statics else 0
    if n_st >= 2**31 or n >= 2**62:
        raise ValueError(f"too many elements for the micro model: {n} robots, {n_st} stationary")
    d = scenario.dim
    pos = np.empty((n, d))
    spc = np.empty(n, dtype=np.int8)
    spos = np.empty((n_st, d))
    sspc = np.empty(n_st, dtype=np.int8)
    groups = [(robots, pos, spc, _PLACE_ROBOTS), (statics, spos, sspc, _PLACE_STATIC)]
    if stationary is not None:
        spos, sspc = _given_stationary(scenario, plan, counts, stationary)
        groups = groups[:1]
    for group, p_out, s_out, code in groups:
        start = 0
        for s in group:
            c = counts[s]
            stop = start + int(c.sum())
            group_key = np.uint64(step_key(np.uint64(mix64(key)), np.uint64(2**32 + code * 97 + s)))
            p_out[start:stop] = _place(c, gt, group_key)
            if scenario.free_cells is not None:  # placed in the free part of their cells
                resample_free(p_out[start:stop], scenario.grid, scenario.environment, int(group_key))
            s_out[start:stop] = s
            start = stop
    return MicroState(
        pos=pos,
        spc=spc,
        status=np.zeros(n, dtype=np.uint8),
        choice=np.full(n, -1, dtype=np.int32),
        target=np.full(n, -1, dtype=np.int32),
        spos=spos,
        sspc=sspc,
        created=np.zeros((plan.n_species, scenario.grid.n_cells), dtype=np.int64),
    )


def build_cells(state: MicroState, plan) -> StationaryCells:
    """Cell list of the stationary elements with cells of edge >= the largest search radius."""
    d = plan.dim
    if plan.max_radius <= 0 or len(state.spos) == 0:
        return StationaryCells(
            spos=state.spos,
            lower=np.zeros(d),
            cell_size=1.0,
            shape=np.ones(d, dtype=np.int64),
            nb_start=np.zeros(2, dtype=np.int64),
            nb_list=np.zeros(0, dtype=np.int32),
        )
    volume = float(np.prod(plan.box.upper - plan.box.lower))
    # 1e-6 wider than the radius: the robot kernel finds its cell with a product by 1 / size,
    # a few ulps from the division used here, and the slack keeps every reactant within the
    # radius inside the robot's 3^d neighbourhood (cell coordinates stay below 2^22 so an
    # ulp is < 1e-9 of a cell).
    size = max(plan.max_radius * (1.0 + 1e-6), (volume / MAX_LIST_CELLS) ** (1.0 / d))
    cl = CellList(state.spos, size, lower=plan.box.lower, upper=plan.box.upper)
    nb_start, nb_list = stencil_lists(cl.starts, cl.order, cl.shape)
    return StationaryCells(
        spos=cl.points, lower=cl.lower, cell_size=cl.cell_size, shape=cl.shape, nb_start=nb_start, nb_list=nb_list
    )


_STATE_FIELDS = ("pos", "spc", "status", "spos", "sspc", "created")
_DTYPES = {
    "pos": np.float64,
    "spc": np.int8,
    "status": np.uint8,
    "spos": np.float64,
    "sspc": np.int8,
    "created": np.int64,
}


class CheckpointError(ValueError):
    """A checkpoint that cannot be resumed: unreadable, or made for another run (the message
    names what differs)."""


def save_checkpoint(path: str | os.PathLike, state: MicroState, outputs: dict, meta: dict) -> None:
    """Write state, the outputs so far and identifying ``meta`` atomically to ``path`` (npz)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {f: getattr(state, f) for f in _STATE_FIELDS}
    arrays.update({f"out_{k}": np.asarray(v) for k, v in outputs.items()})
    arrays["scalars"] = np.array([state.step, state.conflicts], dtype=np.int64)
    arrays["meta"] = np.array(json.dumps(meta, sort_keys=True))
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    write_bytes(path, buffer.getvalue())


def load_checkpoint(path: str | os.PathLike) -> tuple[MicroState, dict, dict]:
    """Read a checkpoint: ``(state, outputs, meta)``; :class:`CheckpointError` if it is not one."""
    try:
        with np.load(path, allow_pickle=False) as z:
            fields = {f: z[f].copy() for f in _STATE_FIELDS}
            outputs = {k[4:]: z[k].copy() for k in z.files if k.startswith("out_")}
            step, conflicts = (int(v) for v in z["scalars"])
            meta = json.loads(str(z["meta"]))
    except FileNotFoundError:
        raise
    except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile) as exc:
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise CheckpointError(
            f"checkpoint {path} is not a readable micro checkpoint ({reason}); delete it to start afresh"
        ) from None
    if not isinstance(meta, dict):
        raise CheckpointError(f"checkpoint {path}: its metadata is not a table; delete it to start afresh")
    n = len(fields["pos"])
    state = MicroState(
        choice=np.full(n, -1, dtype=np.int32),
        target=np.full(n, -1, dtype=np.int32),
        step=step,
        conflicts=conflicts,
        **fields,
    )
    return state, outputs, meta


def verify_checkpoint(
    path, state: MicroState, outputs: dict, meta: dict, *, expect: dict, plan, scenario, out_steps: np.ndarray
) -> None:
    """Refuse a checkpoint that does not belong to this run, with one line naming what differs.

    expect : ``{"scenario_hash", "options", "seed"}`` of the requested run; plan : its
    :class:`~adrswarm.micro.plan.Plan`; out_steps : int64 [n_outputs], the step of each output.
    Checks the identity, the step range, the number of outputs taken by that step, the robot and
    stationary counts, every array's shape and dtype, species codes, status codes and finite
    positions, so a resumed run either continues this very run or stops before any work.
    """

    def refuse(what: str):
        raise CheckpointError(f"checkpoint {path} cannot be resumed: {what}; delete it to start afresh")

    for key, value in expect.items():
        if key not in meta or meta[key] != value:
            refuse(f"it was made with another {key} ({meta.get(key)!r}, this run: {value!r})")
    n_steps = int(out_steps[-1]) if len(out_steps) else 0
    if not 0 <= state.step <= n_steps:
        refuse(f"its step {state.step} is outside this run's 0..{n_steps}")
    counts = scenario.initial_counts().reshape(plan.n_species, -1)
    mobile = np.asarray(plan.mobile, dtype=bool)
    n, n_st = int(counts[mobile].sum()), int(counts[~mobile].sum())
    d, n_s, n_cells = scenario.dim, plan.n_species, scenario.grid.n_cells
    shapes = {"pos": (n, d), "spc": (n,), "status": (n,), "spos": (n_st, d), "sspc": (n_st,), "created": (n_s, n_cells)}
    for field, shape in shapes.items():
        array = getattr(state, field)
        if array.shape != shape:
            what = {"pos": "robots", "spos": "stationary elements"}.get(field)
            if what and array.ndim == 2 and array.shape[1] == d:
                refuse(f"it holds {array.shape[0]} {what}, this run has {shape[0]}")
            refuse(f"array {field} has shape {array.shape}, this run needs {shape}")
        if array.dtype != _DTYPES[field]:
            refuse(f"array {field} has dtype {array.dtype}, this run needs {np.dtype(_DTYPES[field])}")
    taken = int(np.sum(out_steps <= state.step))
    expected = {"counts": (taken, n_s, n_cells), "left": (taken, n_s)}
    n_track = int(expect.get("options", {}).get("track") or 0)
    if n_track:
        expected.update({"track_pos": (taken, n_track, d), "track_spc": (taken, n_track)})
    for name, shape in expected.items():
        got = outputs.get(name)
        if got is None or got.shape != shape or got.dtype.kind not in ("f" if name == "track_pos" else "iu"):
            refuse(
                f"outputs {name} {'missing' if got is None else f'of shape {got.shape}'}: at step "
                f"{state.step} this run has taken {taken} outputs, shape {shape}"
            )

    def codes_ok(codes, want_mobile: bool) -> bool:
        if codes.size == 0:
            return True
        if codes.min() < 0 or codes.max() >= n_s:
            return False
        return bool(np.all(mobile[codes] == want_mobile))

    if not codes_ok(state.spc, True):
        refuse("a robot has a species code that is not a mobile species of this scenario")
    if not codes_ok(state.sspc, False):
        refuse("a stationary element has a species code that is not a stationary species of this scenario")
    if n and state.status.max() > max(ACTIVE, LEFT, CONSUMED):
        refuse(f"a robot has status {int(state.status.max())}, not one of ACTIVE, LEFT, CONSUMED")
    if not (np.isfinite(state.pos).all() and np.isfinite(state.spos).all()):
        refuse("it holds non-finite positions")
