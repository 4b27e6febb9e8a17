r"""Robot tracks of a micro run (option ``track = N``): the positions and species of N robots,
chosen by the seed, at every output time.

The robots are drawn without replacement from the run's robot indices by a generator seeded
with the run's seed (so the same seed tracks the same robots) and kept in increasing index.
A snapshot is a gather of ``N`` rows of the state at an output time, O(N) numpy work per
output, never per step. A robot that was consumed or left through an open side has NaN
position and the species code :data:`NONE_CODE` from then on.

Result variables: ``positions(time, robot, axis)`` [length], ``robot_species(time, robot)``
(int8 species index into the Result's ``species`` coordinate, with CF ``flag_values`` /
``flag_meanings``), coordinates ``robot`` (the tracked robot indices) and ``axis`` ("x", "y", "z").
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from adrswarm.geometry import AXES
from adrswarm.micro.compiled import ACTIVE

__all__ = ["NONE_CODE", "TRACK_SALT", "chosen_robots", "snapshot", "track_variables", "track_problems"]

#: ``robot_species`` of a robot that no longer flies (consumed, or left through an open side).
NONE_CODE = -1
#: Mixed into the seed so the choice of robots is a stream of its own.
TRACK_SALT = 0x7472_6163_6B73


def chosen_robots(n_robots: int, n_track: int, seed: int) -> np.ndarray:
    """``n_track`` distinct robot indices in [0, n_robots), increasing, int64, drawn by ``seed``."""
    rng = np.random.default_rng([int(seed), TRACK_SALT])
    return np.sort(rng.choice(int(n_robots), size=int(n_track), replace=False)).astype(np.int64)


def snapshot(pos: np.ndarray, spc: np.ndarray, status: np.ndarray, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions float64 [k, d] and species int8 [k] of robots ``ids`` (NaN and NONE_CODE for
    robots that are not active)."""
    flying = status[ids] == ACTIVE
    where = np.where(flying[:, None], pos[ids], np.nan)
    species = np.where(flying, spc[ids], NONE_CODE).astype(np.int8)
    return where, species


def track_problems(n_track: int | None, n_robots: int) -> list[str]:
    """Why ``track`` cannot be honoured for a run with ``n_robots`` robots (empty: it can)."""
    if n_track and n_track > n_robots:
        return [f"option track must be in [0, {n_robots}] (the number of robots of this scenario), got {n_track}"]
    return []


def track_variables(scenario, ids: np.ndarray, positions: np.ndarray, species: np.ndarray) -> dict[str, xr.DataArray]:
    """The Result variables of the tracks: ids int64 [k]; positions [n_t, k, d]; species [n_t, k]."""
    d = scenario.dim
    mobile = [i for i, s in enumerate(scenario.species) if s.mobile]
    coords = {
        "robot": (
            "robot",
            np.asarray(ids, dtype=np.int64),
            {"long_name": "index of the tracked robot in the run", "units": "1"},
        ),
    }
    flags = np.array([NONE_CODE] + mobile, dtype=np.int8)
    meanings = " ".join(["none"] + [scenario.species_names[i] for i in mobile])
    position = xr.DataArray(
        np.asarray(positions, dtype=np.float64).reshape(-1, len(ids), d),
        dims=("time", "robot", "axis"),
        coords={**coords, "axis": ("axis", np.array(AXES[:d]), {"long_name": "spatial axis of the position"})},
        attrs={
            "long_name": "position of the tracked robot (NaN once consumed or gone through an open side)",
            "units": scenario.units.length,
        },
    )
    code = xr.DataArray(
        np.asarray(species, dtype=np.int8).reshape(-1, len(ids)),
        dims=("time", "robot"),
        coords=coords,
        attrs={
            "long_name": "species of the tracked robot (index into the species coordinate)",
            "units": "1",
            "flag_values": flags,
            "flag_meanings": meanings,
        },
    )
    return {"positions": position, "robot_species": code}
