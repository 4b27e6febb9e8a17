"""Cost of rates that depend on position and time (docs/model.md 1.1) against constant rates.

Pollination (Par 1) with every encounter rate constant (``k = 10``), as the expression
``10.0 * (y < 12)`` (position: the swarm flies over rows 1-2 only, so both give the same
encounters) and as ``10.0 * (t >= 0)`` (time). Prints, per model, the CPU time of each variant
and its ratio to the constant one measured in the same run (rounds interleaved, the fastest
round of each kept, so other jobs on the machine bias all alike):

* micro: ns per robot-step of ``--robots`` robots over ``--steps`` steps of the first row
  (every robot searches for flowers: the costly case), compilation outside the timing;
* macro (FV co-moving, the default): CPU seconds of a run to ``--t-end``.

Usage: ``python benchmarks/rates.py [--robots 100000] [--steps 100] [--t-end 1.0] [--rounds 3]``
"""

from __future__ import annotations

import argparse
import time

import adrswarm
from adrswarm import simulate
from adrswarm.micro.run import Simulation

VARIANTS = {"constant": 10.0, "position": "10.0 * (y < 12)", "time": "10.0 * (t >= 0)"}


def scenario(k, n_robots: int, t_end: float):
    base = adrswarm.scenarios.pollination(params="par1", n_robots=n_robots)
    data = base.to_dict()
    for r in data["reactions"]:
        r["k"] = k
    data["time"] = {"dt": 0.002, "t_end": t_end, "output_every": t_end}
    return adrswarm.Scenario.from_dict(data)


def measure(scenarios: dict, robots: int, steps: int, rounds: int, macro: dict | None = None) -> tuple[dict, dict]:
    """Per named scenario: micro ns per robot-step over ``steps`` steps after 150 (compiled
    outside the timing; the swarm reaches the first row) and macro CPU seconds of a whole run,
    rounds interleaved and the fastest round of each kept; ``macro``: the macro run's options."""
    macro = macro or {}
    sims = {}
    for name, sc in scenarios.items():
        sims[name] = Simulation(sc, sc.options.micro, seed=1)
        sims[name].advance(150)
        simulate(sc, model="macro", **macro)
    micro_ns = {name: float("inf") for name in scenarios}
    macro_s = {name: float("inf") for name in scenarios}
    for _ in range(rounds):
        for name, sc in scenarios.items():
            c0 = time.process_time()
            sims[name].advance(steps)
            micro_ns[name] = min(micro_ns[name], (time.process_time() - c0) / (steps * robots) * 1e9)
            c0 = time.process_time()
            simulate(sc, model="macro", **macro)
            macro_s[name] = min(macro_s[name], time.process_time() - c0)
    return micro_ns, macro_s


def report(what: str, micro_ns: dict, macro_s: dict, baseline: str = "constant") -> None:
    """The table of times and their ratios to ``baseline``."""
    print(f"{what:>10} {'micro ns/robot-step':>20} {'x ' + baseline:>10} {'macro CPU s':>12} {'x ' + baseline:>10}")
    for name in micro_ns:
        print(
            f"{name:>10} {micro_ns[name]:20.1f} {micro_ns[name] / micro_ns[baseline]:10.2f} "
            f"{macro_s[name]:12.2f} {macro_s[name] / macro_s[baseline]:10.2f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=100_000)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--t-end", type=float, default=1.0)
    parser.add_argument("--rounds", type=int, default=3)
    a = parser.parse_args()
    scenarios = {name: scenario(k, a.robots, a.t_end) for name, k in VARIANTS.items()}
    micro_ns, macro_s = measure(scenarios, a.robots, a.steps, a.rounds)
    print(f"micro: {a.robots} robots, {a.steps} steps over the first row; macro: FV to t = {a.t_end} s")
    report("rate", micro_ns, macro_s)


if __name__ == "__main__":
    main()
