"""The interactive design page (``adrswarm app``): pick a scenario, move its decision variables,
see the macro preview, the objectives and every robot-constraint violation, verify with the micro
model and download the policy and the scenario.

The page's logic lives in modules that need no web library (:mod:`~adrswarm.app.controls`,
:mod:`~adrswarm.app.preview`, :mod:`~adrswarm.app.objectives`, :mod:`~adrswarm.app.violations`,
:mod:`~adrswarm.app.update`, :mod:`~adrswarm.app.verification`, :mod:`~adrswarm.app.downloads`,
:mod:`~adrswarm.app.sources`, :mod:`~adrswarm.app.jobs`); only :mod:`~adrswarm.app.page` and
:mod:`~adrswarm.app.server` import Panel (the ``app`` extra: ``pip install 'adrswarm[app]'``).
See docs/app.md.
"""
