r"""The sliders of the design page: decision variables generated from a scenario.

Every number of a scenario that a designer moves becomes a :class:`Control`, a
:class:`adrswarm.design.Variable` (name, bounds, dotted-path targets, log scale) with the value
the scenario has now:

* rate constants: one control per distinct value of ``k``, setting every reaction that has it
  (``reactions[0].k``, ``reactions[1].k``, ...; the pollination scenario's 16 visits share one);
  a rate given as an expression or read from tables (fields given as data) is not a number to
  slide, and keeps its field while the other sliders move;
* velocities: each motion's numeric, non-zero components (``motions.flight.velocity[0]``);
  a component given as an expression of x, y, z, t is not a number to slide;
* diffusion: each motion's ``D_act`` (``D = D_inh + D_act``);
* population: ``population.n_robots`` (whole numbers);
* time: ``time.t_end``.

Bounds are generated around the current value (log scale for quantities spanning decades), wide
enough to reach the robot limits the page reports (a flight speed above the top speed, a
decision probability ``c_d dt`` above 1). :func:`build` turns slider values into a validated
Scenario through :class:`adrswarm.design.ScenarioTemplate`, so a bad combination is refused
with the same reasons a sweep gives.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from adrswarm.design.variables import ScenarioTemplate, Variable
from adrswarm.scenario import Scenario

__all__ = ["Control", "controls_for", "assignment", "build"]

#: Factor either side of a positive value for log-scaled controls (rate constants, D, robots).
_LOG_SPAN = 10.0
#: Factor below the scenario's robot count the population slider reaches.
_ROBOT_SPAN = 100.0


@dataclass(frozen=True)
class Control:
    """One slider: a decision variable, the scenario's current value, its unit and label.

    integer : whole values only (robot counts); label : text shown beside the slider.
    """

    variable: Variable
    value: float
    label: str
    unit: str = ""
    integer: bool = False

    @property
    def name(self) -> str:
        return self.variable.name


def _log_variable(name: str, value: float, targets=()) -> Variable:
    return Variable(name, value / _LOG_SPAN, value * _LOG_SPAN, tuple(targets), log=True)


def _rate_controls(scenario: Scenario) -> list[Control]:
    unit = scenario.units
    by_value: dict[float, list[int]] = {}
    for i, rs in enumerate(scenario.reactions):
        if not isinstance(rs.k, str):
            by_value.setdefault(float(rs.k), []).append(i)
    controls = []
    for k, indices in by_value.items():
        targets = tuple(f"reactions[{i}].k" for i in indices)
        if len(indices) == 1:
            name = targets[0]
            label = f"k of {scenario.reactions[indices[0]].equation}"
        else:
            name = f"k[{','.join(map(str, indices))}]"
            label = (
                f"k of {len(indices)} reactions"
                if len(indices) == len(scenario.reactions)
                else (f"k of reactions {', '.join(map(str, indices))}")
            )
        if k > 0:
            variable = _log_variable(name, k, targets)
        else:  # a switched-off reaction: let it be switched on up to a unit rate
            variable = Variable(name, 0.0, 1.0, targets)
        controls.append(Control(variable, k, label, f"1/{unit.time} per unit concentration"))
    return controls


def _motion_controls(scenario: Scenario) -> list[Control]:
    L, T = scenario.units.length, scenario.units.time
    axes = "xyz"
    controls = []
    for name, motion in scenario.motions.items():
        for a, component in enumerate(motion.velocity):
            if isinstance(component, str) or component == 0:
                continue
            path = f"motions.{name}.velocity[{a}]"
            c = float(component)
            low, high = (0.0, 2.0 * c) if c > 0 else (2.0 * c, 0.0)
            controls.append(Control(Variable(path, low, high), c, f"v_{axes[a]} of {name}", f"{L}/{T}"))
        path = f"motions.{name}.D_act"
        if isinstance(motion.D_act, str):  # an expression or a table: no slider, as for a velocity
            continue
        D_act = float(motion.D_act)
        if D_act > 0:
            variable = _log_variable(path, D_act)
        else:  # no controller noise yet: up to a spread of one domain side per unit time
            side = min(u - l for l, u in zip(scenario.domain.lower, scenario.domain.upper))
            variable = Variable(path, 0.0, side**2 / 2.0)
        controls.append(Control(variable, D_act, f"D_act of {name}", f"{L}^2/{T}"))
    return controls


def controls_for(scenario: Scenario) -> list[Control]:
    """The sliders of ``scenario``: rate constants, velocities, D_act, robots, t_end (in that order)."""
    controls = _rate_controls(scenario) + _motion_controls(scenario)
    n = scenario.population.n_robots
    if n is not None:
        # down to a hundredth: fewer robots carry more mass each, which raises c_d dt = k m dt / V_e
        variable = Variable("population.n_robots", max(1.0, n / _ROBOT_SPAN), n * _LOG_SPAN, log=True)
        controls.append(Control(variable, float(n), "robots", "", integer=True))
    t_end, dt = float(scenario.time.t_end), float(scenario.time.dt)
    controls.append(
        Control(Variable("time.t_end", max(dt, t_end / _LOG_SPAN), 2.0 * t_end), t_end, "t_end", scenario.units.time)
    )
    return controls


def assignment(controls: Sequence[Control], values: Mapping[str, float]) -> dict:
    """Slider values ``{control name: value}`` to ``{dotted path: value}`` (missing: current value)."""
    out = {}
    for c in controls:
        value = float(values.get(c.name, c.value))
        if c.integer:
            value = int(round(value))
        for target in c.variable.targets:
            out[target] = value
    return out


def build(scenario: Scenario, controls: Sequence[Control], values: Mapping[str, float]) -> Scenario:
    """``scenario`` with the slider values applied; raises
    :class:`adrswarm.design.variables.InfeasibleDesign` with every reason the values are refused."""
    return ScenarioTemplate(base=scenario).build(assignment(controls, values))
