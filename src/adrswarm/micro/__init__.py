"""The micro-continuous model: every robot and object simulated as an agent (model.md section 2)."""

from adrswarm.micro.options import MicroOptions

__all__ = ["MicroOptions"]
