"""Stable steps of the SPH system's explicit integrators (see :mod:`adrswarm.numerics`)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["StabilityBounds"]


@dataclass(frozen=True)
class StabilityBounds:
    """Largest stable steps [time] of an integrator (see :mod:`adrswarm.numerics`).

    diffusion_rate, reaction_rate : the Gershgorin loss rates L [1/time] (``max D sum_j c_ij``
    and ``max_s sum_r k_r x_partner``); dt_diffusion, dt_reaction, dt_max = beta / (2 L) of each
    and of their sum.
    """

    integrator: str
    beta: float
    diffusion_rate: float
    reaction_rate: float

    def _dt(self, rate: float) -> float:
        return self.beta / (2.0 * rate) if rate > 0 else float("inf")

    @property
    def dt_diffusion(self) -> float:
        return self._dt(self.diffusion_rate)

    @property
    def dt_reaction(self) -> float:
        return self._dt(self.reaction_rate)

    @property
    def dt_max(self) -> float:
        return self._dt(self.diffusion_rate + self.reaction_rate)

    def violation(self, dt: float) -> str | None:
        """A message naming the bound that ``dt`` breaks, or None."""
        if dt <= self.dt_max * (1 + 1e-12):
            return None
        which = (
            f"diffusion bound beta / (2 max D sum_j c_ij) = {self.dt_diffusion:.6g}"
            if self.dt_diffusion <= self.dt_reaction
            else f"reaction bound beta / (2 max_s sum_r k_r x_partner) = {self.dt_reaction:.6g}"
        )
        return (
            f"dt = {dt:g} exceeds the stable step {self.dt_max:.6g} of integrator {self.integrator!r} "
            f"(beta = {self.beta}; {which}; combined bound from both rates)"
        )

    def as_dict(self) -> dict:
        return {
            "integrator": self.integrator,
            "beta": self.beta,
            "diffusion_rate": self.diffusion_rate,
            "reaction_rate": self.reaction_rate,
            "dt_diffusion": self.dt_diffusion,
            "dt_reaction": self.dt_reaction,
            "dt_max": self.dt_max,
        }
