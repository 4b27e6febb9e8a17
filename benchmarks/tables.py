"""Cost of fields given as tables (docs/model.md 1.2) against constant fields and formulas.

Pollination (Par 1). Each variant gives the same field three ways, so every run has the same
robots, encounters and masses, and only the evaluation differs:

* ``k``: every encounter rate 10 as a number, as a piecewise-constant table per row
  (``krow``, y with 4 nodes) and as the formula ``10.0 * (y < 100)``;
* ``v``: the flight velocity as numbers ``[8.2, 0]``, as linear tables over x, y, t on the
  8 x 3 x 4 control grid of issue 22 (values 8.2 and 0 at every node: a field the schemes
  must treat as varying in space and time) and as the formulas ``8.2 + 0 * x * t`` written
  so that they are not folded (``8.2 + 1e-30 * x * t``, ``1e-30 * y * t``).

* ``D``: the flight's ``D_act`` as a number and as a linear table over x, y, t on the same grid
  (its value at every node): micro under the policy encounter rule (``r_e`` given) and the FV
  flux scheme with coupled diffusion, the schemes that run a ``D`` that varies
  (docs/model.md 1.2), each against itself with the number.

Prints, per model, the CPU time of each variant and its ratio to the constant one measured in
the same run (rounds interleaved, the fastest round of each kept, so other jobs on the machine
bias all alike): micro in ns per robot-step of ``--robots`` robots over ``--steps`` steps of the
first row, compilation outside the timing; macro (FV, the default method) in CPU seconds of a
run to ``--t-end``.

Usage: ``python benchmarks/tables.py [--robots 100000] [--steps 100] [--t-end 1.0] [--rounds 3]``
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import adrswarm

sys.path.insert(0, str(Path(__file__).parent))
from rates import measure, report  # noqa: E402  (the same timing loop as the rate benchmark)

X_NODES = np.linspace(0.0, 50.0, 9)  # 8 x 3 cells over the orchard, 4 time intervals of the flight
Y_NODES = np.linspace(0.0, 18.0, 4)
T_NODES = np.linspace(0.0, 6.2, 5)


def _grid_table(value: float, units: str = "ft/s") -> dict:
    values = np.full((len(X_NODES), len(Y_NODES), len(T_NODES)), value)
    return {
        "axes": ["x", "y", "t"],
        "x": X_NODES.tolist(),
        "y": Y_NODES.tolist(),
        "t": T_NODES.tolist(),
        "values": values.tolist(),
        "units": units,
    }


KROW = {
    "axes": ["y"],
    "y": [0.0, 6.0, 12.0, 18.0],
    "values": [10.0] * 4,
    "interpolation": "constant",
    "units": "ft^2 s-1",
}  # a bimolecular rate in 2-D: length^2/(mass time), mass in the scenario's own unit
VARIANTS = {
    "constant": ({}, 10.0, [8.2, 0.0]),
    "k table": ({"krow": KROW}, "krow", [8.2, 0.0]),
    "k formula": ({}, "10.0 * (y < 100)", [8.2, 0.0]),
    "v table": ({"vx": _grid_table(8.2), "vy": _grid_table(0.0)}, 10.0, ["vx", "vy"]),
    "v formula": ({}, 10.0, ["8.2 + 1e-30 * x * t", "1e-30 * y * t"]),
}


def scenario(tables: dict, k, velocity, n_robots: int, t_end: float):
    data = adrswarm.scenarios.pollination(params="par1", n_robots=n_robots).to_dict()
    for r in data["reactions"]:
        r["k"] = k
    data["motions"]["flight"]["velocity"] = velocity
    data["tables"] = tables
    data["time"] = {"dt": 0.002, "t_end": t_end, "output_every": t_end}
    return adrswarm.Scenario.from_dict(data)


def diffusion_cost(robots: int, steps: int, t_end: float, rounds: int) -> tuple[dict, dict]:
    """With D_act a number and a table of its value: micro ns per robot-step (encounter
    "policy" with r_e = Par 1's sigma, which a D that varies needs; as :func:`rates.measure`)
    and CPU seconds of the FV flux scheme with coupled diffusion, rounds interleaved, the
    fastest kept."""
    D_act = adrswarm.scenarios.pollination(params="par1").motions["flight"].D_act
    fv = {"method": "fv", "fv": {"advection": "flux", "diffusion": "coupled"}}
    runs = {}
    for name, tables, D in (("constant D", {}, D_act), ("D table", {"Dg": _grid_table(D_act, "ft^2/s")}, "Dg")):
        data = scenario(tables, 10.0, [8.2, 0.0], robots, t_end).to_dict()
        data["motions"]["flight"]["D_act"] = D
        sc = adrswarm.Scenario.from_dict(data)
        runs[name] = sc.with_options("micro", encounter="policy", r_e=(2.0 * D_act * sc.time.dt) ** 0.5)
    return measure(runs, robots, steps, rounds, macro=fv)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=100_000)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--t-end", type=float, default=1.0)
    parser.add_argument("--rounds", type=int, default=3)
    a = parser.parse_args()
    scenarios = {name: scenario(*variant, a.robots, a.t_end) for name, variant in VARIANTS.items()}
    micro_ns, macro_s = measure(scenarios, a.robots, a.steps, a.rounds)
    print(f"micro: {a.robots} robots, {a.steps} steps over the first row; macro: FV to t = {a.t_end} s")
    report("field", micro_ns, macro_s)
    for table, formula in (("k table", "k formula"), ("v table", "v formula")):
        print(
            f"{table} / {formula}: micro {micro_ns[table] / micro_ns[formula]:.2f}, "
            f"macro {macro_s[table] / macro_s[formula]:.2f}"
        )
    dm, dM = diffusion_cost(a.robots, a.steps, a.t_end, a.rounds)
    print(
        f"D_act as a table (x, y, t) / as a number: micro (encounter policy) {dm['D table']:.1f} / "
        f"{dm['constant D']:.1f} ns per robot-step = {dm['D table'] / dm['constant D']:.2f}; FV flux scheme with "
        f"coupled diffusion to t = {a.t_end} s {dM['D table']:.2f} / {dM['constant D']:.2f} CPU s = "
        f"{dM['D table'] / dM['constant D']:.2f} (co-moving FV and SPH refuse a D that varies, docs/model.md 1.2)"
    )


if __name__ == "__main__":
    main()
