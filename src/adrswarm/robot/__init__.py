"""The exported policy on the robot: C code generation, a Python reference runtime and a
harness that flies a swarm of robots each running only the exported code (docs/robots.md)."""

from adrswarm.robot.program import ExportError, RobotProgram, program_of
from adrswarm.robot.runtime import Command, Decision, Runtime

__all__ = ["ExportError", "RobotProgram", "program_of", "Runtime", "Command", "Decision"]
