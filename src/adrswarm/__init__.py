"""adrswarm: top-down design of robot-swarm control policies with advection-diffusion-reaction models.

>>> import adrswarm
>>> scenario = adrswarm.scenarios.pollination(params="par1", n_robots=10_000)
>>> result = adrswarm.simulate(scenario, model="macro")
>>> result["mass"].sel(species="P1").values[-1]
"""

from adrswarm import scenarios
from adrswarm._version import __version__
from adrswarm.compare import compare
from adrswarm.network import Reaction, compile_network
from adrswarm.result import load_result, save_result
from adrswarm.scenario import Scenario, ScenarioError, load_scenario
from adrswarm.simulate import simulate

__all__ = [
    "__version__",
    "Scenario",
    "ScenarioError",
    "load_scenario",
    "simulate",
    "compare",
    "save_result",
    "load_result",
    "scenarios",
    "Reaction",
    "compile_network",
    "environment",
]


_LAZY_SUBMODULES = ("policy", "design", "metrics", "plot", "reproduce", "micro", "macro", "wellmixed")


def __getattr__(name: str):
    # Heavier submodules load on first use, so `import adrswarm` stays fast.
    if name in _LAZY_SUBMODULES:
        import importlib

        return importlib.import_module(f"adrswarm.{name}")
    raise AttributeError(f"module 'adrswarm' has no attribute {name!r}")


def environment() -> str:
    """Versions, threads and numba settings, for bug reports (also ``adrswarm info``)."""
    from adrswarm.info import environment_report

    return environment_report()
