"""The macro-continuous model: the ADR PDEs solved by SPH (model.md sections 3-4)."""

from adrswarm.macro.options import MacroOptions

__all__ = ["MacroOptions"]
