r"""What ``adrswarm reproduce`` runs: the full plan (the paper's sizes) and the quick one (CI).

A :class:`Plan` holds every size, seed count and sweep range of the reproduction, so the quick
smoke test exercises exactly the code of the full run on smaller numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

__all__ = ["Plan", "FULL", "QUICK", "LAYOUTS", "SETS", "plan_for", "population", "PAPER_N"]

#: The paper's swarm: 1e4 robots and 1e4 flowers per plant.
PAPER_N = 10_000


def population(n_robots: int) -> dict:
    """Scenario arguments for ``n_robots`` robots at the paper's concentrations.

    Flowers carry the robots' mass m = 6 / N (docs/model.md 5.4), so the flower concentrations stay
    the paper's (x0_Uk = 0.375) only if the flowers per plant scale with N: 1e4 robots, 1e4 per
    plant. With that, the macro problem is the same for every N and only the micro sampling
    changes.
    """
    n = int(n_robots)
    return {} if n == PAPER_N else {"n_robots": n, "flowers_per_plant": n}


#: Table I parameter sets, in the paper's order.
SETS = ("par1", "par2", "par3", "par4")

#: Orchard layouts: the documented default (docs/model.md 5.1) and two other plausible readings of
#: Fig. 1 (canopy size and hive position are not recoverable from the text).
LAYOUTS: dict[str, dict] = {
    "default": {},
    "small canopy, hive on the middle plant": {
        "canopy": (3.0, 3.0),
        "hive": ((1.0, 7.5), (3.0, 10.5)),
    },
    "large canopy, hive lying high": {
        "canopy": (5.0, 5.0),
        "hive": ((0.0, 11.0), (3.0, 13.0)),
    },
}


@dataclass(frozen=True)
class Plan:
    """Sizes of one reproduction.

    n_robots : robots of the Fig. 2-4 and Fig. 6 micro runs; seeds : micro seeds per ensemble;
    n_sweep : robot counts of the eps-against-N study, with ``n_sweep_seeds`` seeds each (the
    largest N gets one); eps_time [s] : the time of that study and the end of its runs (Par 1;
    4.5 s: after the third row, so P1 and P2 both exist, at 73 % of a flight's cost); h_values [ft] : macro
    smoothing lengths of the floor study (dr = h / 2); k_macro, k_micro : Fig. 6 rate constants;
    timing_n : robot counts of Fig. 5; timing_repeats : repeats per timing (the minimum is kept);
    macro_steps : (integrator, dt [s]) candidates for the best accurate macro step; layouts :
    names from :data:`LAYOUTS` of the sensitivity study, over the rate constants sensitivity_k and
    the parameter sets sensitivity_sets; workers : processes for ensembles.
    """

    name: str
    n_robots: int = 10_000
    seeds: int = 5
    n_sweep: tuple[int, ...] = (1_000, 3_000, 10_000, 30_000, 100_000, 1_000_000)
    n_sweep_seeds: int = 2
    eps_time: float = 4.5
    h_values: tuple[float, ...] = (2.0, 1.0, 0.5)
    k_macro: tuple[float, ...] = tuple(float(k) for k in range(1, 16))
    k_micro: tuple[float, ...] = (1.0, 3.0, 10.0, 15.0)
    timing_n: tuple[int, ...] = (1_000, 2_000, 5_000, 10_000, 20_000, 50_000)
    timing_repeats: int = 2
    macro_steps: tuple[tuple[str, float], ...] = (
        ("euler", 0.005),
        ("euler", 0.01),
        ("rk2", 0.01),
        ("rk2", 0.02),
        ("rk4", 0.02),
        ("rk4", 0.05),
        ("rk4", 0.1),
    )
    macro_reference: tuple[str, float] = ("rk4", 0.001)
    step_tolerance: float = 0.01
    sensitivity_layouts: tuple[str, ...] = tuple(LAYOUTS)
    sensitivity_k: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 15.0)
    sensitivity_sets: tuple[str, ...] = ("par1", "par2")
    workers: int = 2
    extra: dict = field(default_factory=dict)

    def with_(self, **changes) -> Plan:
        return replace(self, **changes)


FULL = Plan(name="full")

QUICK = Plan(
    name="quick",
    n_robots=2_000,
    seeds=2,
    n_sweep=(2_000, 4_000),
    n_sweep_seeds=2,
    eps_time=4.5,
    h_values=(2.0, 1.0),
    k_macro=(1.0, 3.0, 6.0, 10.0, 15.0),
    k_micro=(3.0, 10.0),
    timing_n=(2_000, 4_000),
    timing_repeats=1,
    macro_steps=(("euler", 0.01), ("rk4", 0.05)),
    macro_reference=("rk4", 0.005),
    sensitivity_layouts=("default", "small canopy, hive on the middle plant"),
    sensitivity_k=(1.0, 5.0, 15.0),
    sensitivity_sets=("par1",),
)


def plan_for(quick: bool) -> Plan:
    """The quick plan (CI smoke test) or the full one."""
    return QUICK if quick else FULL
