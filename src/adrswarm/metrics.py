r"""Pollination metrics of a Result (docs/model.md 5.7, the paper's Fig. 6).

With ``M_s(t)`` the total mass of species ``s`` (the Result's ``mass`` variable):

    M_0        = M_U1 + M_U2 + M_P1 + M_P2        (all flower mass, conserved)
    eta_poll   = (M_P1 + M_P2) / M_0              (fraction of flowers pollinated)
    eta_waste  = M_W / M_0                        (unproductive visits per flower)
    ratio      = eta_poll / eta_waste

Every function takes a Result of any model and ``time``: ``None`` gives one value per output time
(a ``[n_t]`` array), a number gives a float at the output time equal to it (to a relative
tolerance of 1e-6 of the time span; an absent time is an error, never interpolated).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

__all__ = [
    "species_mass",
    "eta_poll",
    "eta_waste",
    "pollination_ratio",
    "pollinated_fraction",
    "time_index",
]

POLLINATED = ("P1", "P2")
UNPOLLINATED = ("U1", "U2")
WASTE = ("W",)


def time_index(result: xr.Dataset, time: float, rtol: float = 1e-6) -> int:
    """Index of the output time equal to ``time`` [time] (within ``rtol`` of the time span)."""
    times = np.asarray(result["time"].values, dtype=np.float64)
    if times.size == 0:
        raise ValueError("the Result has no output times")
    i = int(np.argmin(np.abs(times - time)))
    scale = max(float(np.ptp(times)), abs(float(time)), 1.0)
    if abs(times[i] - time) > rtol * scale:
        raise ValueError(
            f"time={time} is not an output time of the Result (outputs span "
            f"[{times[0]:g}, {times[-1]:g}], nearest {times[i]:g}); "
            "add it to the scenario's output_times"
        )
    return i


def species_mass(result: xr.Dataset, species, time: float | None = None) -> np.ndarray | float:
    """Summed mass of ``species`` (a name or names) [mass]: ``[n_t]`` array, or a float at
    ``time``."""
    names = [species] if isinstance(species, str) else list(species)
    present = set(result["species"].values.astype(str))
    missing = [s for s in names if s not in present]
    if missing:
        raise ValueError(f"species {missing} not in the Result (it has {sorted(present)})")
    m = result["mass"].sel(species=names).values.sum(axis=1)
    if time is None:
        return np.asarray(m, dtype=np.float64)
    return float(m[time_index(result, time)])


def _ratio(num, den):
    # 0/0 is NaN (nothing happened yet), x/0 is inf: never a silent 0.
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.true_divide(num, den)
    return float(out) if np.ndim(out) == 0 else out


def _flower_mass(result, time):
    m0 = species_mass(result, POLLINATED + UNPOLLINATED, time)
    if np.any(np.asarray(m0) <= 0):
        raise ValueError("the Result has no flower mass (M_U1 + M_U2 + M_P1 + M_P2 = 0)")
    return m0


def pollinated_fraction(result: xr.Dataset, time: float | None = None, cultivar: int | None = None):
    """Fraction of flowers pollinated: ``M_Pk / (M_Uk + M_Pk)`` for ``cultivar`` k in {1, 2},
    or over both cultivars when ``cultivar`` is None (then it equals :func:`eta_poll`)."""
    if cultivar is None:
        return _ratio(species_mass(result, POLLINATED, time), _flower_mass(result, time))
    if cultivar not in (1, 2):
        raise ValueError(f"cultivar must be 1, 2 or None, got {cultivar!r}")
    total = species_mass(result, (f"U{cultivar}", f"P{cultivar}"), time)
    if np.any(np.asarray(total) <= 0):
        raise ValueError(f"the Result has no flowers of cultivar {cultivar}")
    return _ratio(species_mass(result, f"P{cultivar}", time), total)


def eta_poll(result: xr.Dataset, time: float | None = None):
    """``eta_poll = (M_P1 + M_P2) / M_0`` [1]: float at ``time`` or ``[n_t]`` array."""
    return pollinated_fraction(result, time)


def eta_waste(result: xr.Dataset, time: float | None = None):
    """``eta_waste = M_W / M_0`` [1]: float at ``time`` or ``[n_t]`` array."""
    return _ratio(species_mass(result, WASTE, time), _flower_mass(result, time))


def pollination_ratio(result: xr.Dataset, time: float | None = None):
    """``eta_poll / eta_waste = (M_P1 + M_P2) / M_W`` [1]; NaN where both are 0, inf where only
    ``M_W`` is 0."""
    return _ratio(species_mass(result, POLLINATED, time), species_mass(result, WASTE, time))
