"""Ties of a campaign's flights (docs/campaigns.md): :class:`CarryOver` starts a flight from the
previous one's state, :class:`KeepRegionSize` and :func:`moving_region` move a region as a
decision variable while keeping its size."""

from __future__ import annotations

from dataclasses import dataclass

from adrswarm.design.variables import InfeasibleDesign, ScenarioTemplate, Variable
from adrswarm.flight_state import FlightState
from adrswarm.scenario import Scenario, ScenarioError

__all__ = ["CarryOver", "KeepRegionSize", "moving_region"]


@dataclass(frozen=True)
class CarryOver:
    """A tie (applied after a design point is built) that starts the flight from ``state``
    (its robots fly): :meth:`FlightState.start`. Lets the optimisers plan the next flight."""

    state: FlightState

    def apply(self, scenario: Scenario) -> Scenario:
        try:
            return self.state.start(scenario)
        except ScenarioError as exc:
            raise InfeasibleDesign(exc.problems) from None


@dataclass(frozen=True)
class KeepRegionSize:
    """A tie that keeps an initial region's size while a variable moves its lower corner:
    ``upper = lower + size`` for ``initial[index]`` (a single box); size [length] per axis, None
    to leave an axis alone. The hive lane of a pollination campaign is ``initial[0].region.lower[1]``."""

    index: int
    size: tuple[float | None, ...]

    @classmethod
    def of(cls, scenario: Scenario, index: int) -> KeepRegionSize:
        """Keep the size that ``initial[index]``'s box has in ``scenario``."""
        if not 0 <= index < len(scenario.initial):
            raise ScenarioError([f"initial[{index}] does not exist (the scenario has {len(scenario.initial)})"])
        region = scenario.initial[index].region
        if isinstance(region, list) or not hasattr(region, "upper"):
            raise ScenarioError([f"initial[{index}].region must be a single rectangle to keep its size"])
        return cls(index, tuple(float(u - lo) for lo, u in zip(region.lower, region.upper)))

    def apply(self, scenario: Scenario) -> Scenario:
        data = scenario.to_dict()
        try:
            region = data["initial"][self.index]["region"]
        except IndexError:
            raise InfeasibleDesign([f"initial[{self.index}] does not exist"]) from None
        if isinstance(region, list) or region.get("shape") != "rectangle":
            raise InfeasibleDesign([f"initial[{self.index}].region must be a single rectangle to keep its size"])
        region["upper"] = [
            lo + s if s is not None else up for lo, up, s in zip(region["lower"], region["upper"], self.size)
        ]
        try:
            return Scenario.from_dict(data)
        except ScenarioError as exc:
            raise InfeasibleDesign(exc.problems) from None


def moving_region(scenario: Scenario, index: int, axis: int, lower: float, upper: float, name: str | None = None):
    """Make the lower corner of ``initial[index]``'s box a decision variable along ``axis`` (0 = x),
    in ``[lower, upper]``, keeping the box's size: ``(template, variable, tie)``.

    The template's box spans ``[lower, upper + size)`` on that axis, so that every value builds
    a valid scenario; the tie (:class:`KeepRegionSize`, apply it after the variable) then gives
    the box its size again. The pollination hive lane is ``moving_region(plan, 0, 1, 0, 15)``.
    """
    keep = KeepRegionSize.of(scenario, index)
    data = scenario.to_dict()
    region = data["initial"][index]["region"]
    region["lower"][axis], region["upper"][axis] = float(lower), float(upper) + keep.size[axis]
    size = tuple(s if a == axis else None for a, s in enumerate(keep.size))
    label = name or f"initial{index}_{'xyz'[axis]}"
    variable = Variable(label, float(lower), float(upper), targets=(f"initial[{index}].region.lower[{axis}]",))
    return ScenarioTemplate(base=Scenario.from_dict(data)), variable, KeepRegionSize(index, size)
