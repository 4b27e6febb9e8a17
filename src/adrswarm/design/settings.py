r"""How a design study runs its model: :class:`RunSettings`, the arguments that
:func:`~adrswarm.design.sweep`, :func:`~adrswarm.design.optimize` and
:func:`~adrswarm.design.ensemble` take the same way (the model and its options, ties,
constraints, the run cache, the cluster and the progress bar).

Give them as one ``settings=RunSettings(...)``, or as keywords of the same names
(``sweep(..., model="micro", workers=2)``), not both.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace

from adrswarm.design.cache import ResultCache, default_cache_dir
from adrswarm.design.evaluate import Evaluator
from adrswarm.design.executor import open_client

__all__ = ["RunSettings", "make_cache"]


def make_cache(cache) -> ResultCache | None:
    """``None``: the default directory; ``False``: no cache; a path or a ResultCache."""
    if cache is False:
        return None
    if cache is None or cache is True:
        return ResultCache(default_cache_dir())
    return cache if isinstance(cache, ResultCache) else ResultCache(cache)


@dataclass(frozen=True)
class RunSettings:
    """The model a study evaluates and where it runs.

    model : the model of every run (``simulate``'s name; None: the study's default, "macro" for
        sweep and optimize, "micro" for ensemble). options : its options.
    ties : e.g. ``[FlightSpeedTie(16.4)]``, applied to every design; constraints :
        :class:`adrswarm.policy.RobotConstraints` a design must meet.
    cache : None (default directory), False (off), a directory or a ResultCache; points found in
        it are loaded, not run, so a killed study rerun computes only what is missing.
    client / scheduler / workers / processes : an existing Client, a scheduler address, or the
        size of the LocalCluster started for the study (default 2 threads of this process;
        ``processes=True``: worker processes over TLS, see :mod:`adrswarm.design.executor`).
    progress : show a progress bar.
    """

    model: str | None = None
    options: Mapping = field(default_factory=dict)
    ties: Sequence = ()
    constraints: object = None
    cache: object = None
    client: object = None
    scheduler: str | None = None
    workers: int | None = None
    processes: bool = False
    progress: bool = False

    @classmethod
    def resolve(cls, settings: RunSettings | None, keywords: dict, caller: str, model: str) -> RunSettings:
        """The settings of a call of ``caller``: ``settings`` or the keywords of the same names
        (not both), with ``model`` for an unset model; a keyword it does not know is a TypeError."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(keywords) - names)
        if unknown:
            raise TypeError(
                f"{caller}() got an unexpected keyword argument {unknown[0]!r} "
                f"(run settings: {', '.join(sorted(names))})"
            )
        if settings is not None and keywords:
            raise TypeError(
                f"{caller}() takes settings=RunSettings(...) or its keywords, not both "
                f"(got {', '.join(sorted(keywords))})"
            )
        if settings is not None and not isinstance(settings, RunSettings):
            raise TypeError(f"settings must be a RunSettings, got {type(settings).__name__}")
        chosen = settings if settings is not None else cls(**keywords)
        options = dict(chosen.options or {})
        return replace(chosen, model=chosen.model or model, options=options, ties=tuple(chosen.ties))

    def in_process(self, caller: str) -> RunSettings:
        """These settings, refused in one line if they name a cluster or cache (``caller`` flies
        its runs one after the other in this process)."""
        given = [n for n in ("constraints", "cache", "client", "scheduler", "workers") if getattr(self, n) is not None]
        given += ["processes"] if self.processes else []
        if given:
            raise TypeError(
                f"{caller}() runs its flights in this process: {', '.join(given)} do not apply "
                "(its run settings are model, options, ties and progress)"
            )
        return self

    def evaluator(self, template, objectives, seed):
        """The :class:`~adrswarm.design.evaluate.Evaluator` of these settings (runs with ``seed``)."""
        return Evaluator(
            template,
            tuple(objectives),
            self.model,
            dict(self.options),
            seed,
            self.ties,
            self.constraints,
            make_cache(self.cache),
        )

    def open_client(self):
        """The study's dask client (a context manager; see :func:`adrswarm.design.executor.open_client`)."""
        return open_client(self.client, self.scheduler, self.workers, self.processes)

    def attrs(self) -> dict:
        """The attributes every study's Dataset records of its runs."""
        return {"model": self.model, "options": json.dumps(dict(self.options), sort_keys=True)}
