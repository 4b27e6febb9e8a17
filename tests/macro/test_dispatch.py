"""The macro model dispatches ``check`` and ``run`` to the method that ``options.method`` names."""

from __future__ import annotations

import pytest

from adrswarm.macro import run as macro
from adrswarm.macro.fv import run as fv_run
from adrswarm.macro.sph import run as sph_run
from adrswarm.scenarios import pollination


@pytest.mark.parametrize(("method", "module"), [("fv", fv_run), ("paper", sph_run), ("sph", sph_run)])
def test_each_method_is_dispatched_to_its_module(method, module, monkeypatch):
    calls = {}

    def fake_run(scenario, *, seed, progress, options):
        calls["run"] = options.method
        return "result"

    def fake_check(scenario, options):
        calls["check"] = options.method
        return ["a problem"]

    monkeypatch.setattr(module, "run", fake_run)
    monkeypatch.setattr(module, "check", fake_check)
    options = pollination().options.macro.model_copy(update={"method": method})
    assert macro.method_module(options) is module
    assert macro.check(pollination(t_end=0.1), options) == ["a problem"]
    assert macro.run(pollination(t_end=0.1), seed=None, progress=False, options=options) == "result"
    assert calls == {"run": method, "check": method}
