"""Write ``examples/wind.nc``: a measured-style wind over the orchard, for
``examples/pollination-windfield.toml`` (docs/examples.md).

The file follows the CF conventions a wind product uses: coordinates ``x``, ``y`` in metres
(``projection_x_coordinate``, ``projection_y_coordinate``) and ``t`` in seconds since the
launch (a CF time, "seconds since" the launch date and hour; adrswarm counts t from that
reference), variables ``eastward_wind`` and ``northward_wind`` in ``m s-1``, dimensions in CF order
``(time, y, x)``. The scenario works in feet; adrswarm converts on reading.

The wind: a crosswind towards +y that rises from 0.05 to 0.25 m/s (0.16 to 0.82 ft/s) as a
gust arrives between t = 1.5 and 3.5 s, stronger over the middle of the orchard (x about 7.5 m)
than at its ends, and a head wind against the flight (-x) of 0.1 m/s over the rows nearest the
hive (small y), fading to 0 at the far side. Nodes every 1 m in x (0-16 m), every 0.5 m in y
(0-6 m) and every 0.5 s (0-7 s): the orchard is 15.24 m x 5.49 m, the flight 6.2 s.

Usage: ``python examples/make_wind.py [--out examples/wind.nc]``
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from adrswarm.atomic import atomic_path
from adrswarm.tables import Table, to_dataset

X = np.arange(0.0, 16.0 + 1e-9, 1.0)  # [m]
Y = np.arange(0.0, 6.0 + 1e-9, 0.5)  # [m]
T = np.arange(0.0, 7.0 + 1e-9, 0.5)  # [s]


def wind() -> tuple[np.ndarray, np.ndarray]:
    """Eastward and northward wind [m/s] on the (x, y, t) nodes, float64 [n_x, n_y, n_t]."""
    x, y, t = np.meshgrid(X, Y, T, indexing="ij")
    gust = 0.5 + 0.5 * np.tanh((t - 2.5) / 0.5)  # 0 before 1.5 s, 1 after 3.5 s
    across = 1.0 - 0.5 * ((x - 7.5) / 7.5) ** 2  # 1 over the middle, 0.5 at the ends
    northward = (0.05 + 0.2 * gust) * across
    eastward = -0.1 * np.clip(1.0 - y / 6.0, 0.0, 1.0)
    return eastward, northward


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("wind.nc"))
    a = parser.parse_args()
    eastward, northward = wind()
    grid = ("x", "y", "t"), (X, Y, T)
    tables = {
        "eastward_wind": Table(*grid, eastward, units="m s-1"),
        "northward_wind": Table(*grid, northward, units="m s-1"),
    }
    ds = to_dataset(
        tables,
        {"x": "m", "y": "m", "t": "seconds since 2026-05-01 09:00:00"},
        standard_names={name: name for name in tables},
        attrs={
            "title": "Wind over the blueberry orchard (synthetic, for adrswarm's example)",
            "source": "examples/make_wind.py",
            "history": "written by examples/make_wind.py",
        },
    )
    ds = ds.transpose("t", "y", "x")
    ds["t"].attrs["long_name"] = "time since the swarm's launch"
    with atomic_path(a.out) as tmp:  # a crash leaves no half file
        ds.to_netcdf(tmp, engine="h5netcdf")
    print(f"wrote {a.out}: {dict(ds.sizes)}")


if __name__ == "__main__":
    main()
