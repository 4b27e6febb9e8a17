"""Fixtures of the micro-model tests."""

from __future__ import annotations

import pytest


@pytest.fixture
def interrupt_after(monkeypatch):
    """``interrupt_after(n)``: the micro run sees Ctrl-C at its (n + 1)-th check of the interrupt
    flag, as if the user pressed it then (the simulator's ``_Interrupt`` replaced; ``monkeypatch``
    undoes it)."""
    from adrswarm.micro import run as simulator

    def install(n: int) -> None:
        class StopAfterChecks(simulator._Interrupt):
            checks = 0

            @property
            def hit(self):
                StopAfterChecks.checks += 1
                return StopAfterChecks.checks > n

            @hit.setter
            def hit(self, value):
                pass

        monkeypatch.setattr(simulator, "_Interrupt", StopAfterChecks)

    return install
