"""The micro-continuous model: every robot and object simulated as an agent (docs/model.md section 2).

Modules: ``plan`` (scenario to kernel arrays, realisability checks), ``state`` (structure-of-arrays
state, placement, checkpoints), ``random`` (counter-based streams), ``compiled`` (numba code),
``run`` (``check`` and ``run``: progress, Ctrl-C, resume).
"""
