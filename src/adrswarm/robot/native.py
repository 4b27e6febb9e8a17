r"""The generated C compiled with the system compiler and called through ctypes (tests, harness).

:func:`compile_policy` writes the export, compiles it into a shared library with ``cc`` (or
``$CC``) and returns a :class:`NativeRuntime`, whose ``command``/``step``/``retarget`` mirror
:class:`adrswarm.robot.runtime.Runtime` so that the two can be held equal call for call.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
from pathlib import Path

from adrswarm.robot.codegen import SOURCE, export_c
from adrswarm.robot.program import ExportError, RobotProgram, program_of
from adrswarm.robot.runtime import Command, Decision

__all__ = ["CFLAGS", "compiler", "compile_shared", "compile_policy", "NativeRuntime", "CCommand", "CDecision", "CClaim"]

#: C99, warnings as errors, optimised but without value-changing optimisations.
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-ffp-contract=off", "-Wall", "-Wextra", "-pedantic", "-Werror")


class CCommand(ctypes.Structure):
    _fields_ = [
        ("velocity", ctypes.c_double * 3),
        ("D", ctypes.c_double),
        ("D_act", ctypes.c_double),
        ("sigma", ctypes.c_double),
        ("r_e", ctypes.c_double),
    ]


class CDecision(ctypes.Structure):
    _fields_ = [
        ("task", ctypes.c_int32),
        ("reaction", ctypes.c_int32),
        ("object", ctypes.c_int32),
        ("object_kind", ctypes.c_int32),
        ("partner", ctypes.c_int32),
        ("partner_task", ctypes.c_int32),
        ("command", CCommand),
    ]


class CClaim(ctypes.Structure):
    _fields_ = [("actor", ctypes.c_int64), ("partner", ctypes.c_int64), ("reaction", ctypes.c_int32)]


def compiler() -> str:
    """The C compiler: ``$CC`` or ``cc``; raises ExportError naming what is missing."""
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        raise ExportError(f"no C compiler {cc!r} on PATH; install one (gcc or clang) or set CC")
    return cc


def compile_shared(sources: list[Path], out: Path, extra: tuple[str, ...] = ()) -> Path:
    """Compile C sources into the shared library ``out`` (raises ExportError with the compiler's output)."""
    cmd = [compiler(), *CFLAGS, *extra, "-shared", "-o", str(out), *map(str, sources), "-lm"]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise ExportError(f"compiling {', '.join(map(str, sources))} failed: {done.stderr.strip()[:2000]}")
    return out


def _bind(lib: ctypes.CDLL) -> ctypes.CDLL:
    dbl3 = ctypes.POINTER(ctypes.c_double)
    lib.adrs_command_of.argtypes = [ctypes.c_int32, dbl3, ctypes.c_int64, ctypes.POINTER(CCommand)]
    lib.adrs_step.argtypes = [
        ctypes.c_int32,
        dbl3,
        dbl3,
        ctypes.c_int64,
        ctypes.POINTER(ctypes.c_int32),
        ctypes.c_int32,
        ctypes.POINTER(ctypes.c_int32),
        ctypes.c_int32,
        ctypes.c_double,
        ctypes.POINTER(CDecision),
    ]
    lib.adrs_resolve.argtypes = [
        ctypes.c_int64,
        ctypes.c_int32,
        dbl3,
        ctypes.c_int64,
        ctypes.POINTER(CClaim),
        ctypes.c_int32,
        ctypes.POINTER(ctypes.c_uint8),
        ctypes.POINTER(CDecision),
    ]
    lib.adrs_retarget.argtypes = [
        ctypes.c_int32,
        ctypes.c_int32,
        ctypes.c_int32,
        dbl3,
        ctypes.c_int64,
        ctypes.c_double,
        ctypes.POINTER(CDecision),
    ]
    for name in ("adrs_command_of", "adrs_step", "adrs_retarget", "adrs_resolve"):
        getattr(lib, name).restype = ctypes.c_int
    lib.adrs_stream.argtypes = [ctypes.c_uint64, ctypes.c_int64, ctypes.c_int64]
    lib.adrs_stream.restype = ctypes.c_uint64
    for name in ("adrs_uniform", "adrs_normal"):
        getattr(lib, name).argtypes = [ctypes.POINTER(ctypes.c_uint64)]
        getattr(lib, name).restype = ctypes.c_double
    return lib


def _command(c: CCommand) -> Command:
    return Command(tuple(c.velocity), c.D, c.D_act, c.sigma, c.r_e)


class NativeRuntime:
    """The compiled export of a policy, with :class:`~adrswarm.robot.runtime.Runtime`'s methods."""

    def __init__(self, library: Path, program: RobotProgram):
        self.path = Path(library)
        self.lib = _bind(ctypes.CDLL(str(library)))
        self.program = program
        self.kinds = program.kinds
        self.dt = program.dt
        self._x0, self._x1 = (ctypes.c_double * 3)(), (ctypes.c_double * 3)()
        self._cmd, self._dec = CCommand(), CDecision()
        self._sensed = (ctypes.c_int32 * 64)()
        self._heard = (ctypes.c_int32 * 64)()

    @staticmethod
    def _fill(buf, x):
        x = list(x)
        for a in range(3):
            buf[a] = float(x[a]) if a < len(x) else 0.0
        return buf

    def _decision(self, status: int) -> Decision:
        d = self._dec
        return Decision(
            d.task, d.reaction, d.object, d.object_kind, _command(d.command), status, d.partner, d.partner_task
        )

    def command(self, task: int, x, step: int) -> Command:
        self.lib.adrs_command_of(task, self._fill(self._x0, x), step, ctypes.byref(self._cmd))
        return _command(self._cmd)

    @staticmethod
    def _codes(buf, codes):
        if len(codes) > len(buf):
            buf = (ctypes.c_int32 * (2 * len(codes)))()
        for j, kind in enumerate(codes):
            buf[j] = int(kind)
        return buf

    def step(self, task: int, x_start, x, step: int, sensed, u: float, heard=()) -> Decision:
        sensed, heard = list(sensed), list(heard)
        self._sensed, self._heard = self._codes(self._sensed, sensed), self._codes(self._heard, heard)
        status = self.lib.adrs_step(
            task,
            self._fill(self._x0, x_start),
            self._fill(self._x1, x),
            step,
            self._sensed,
            len(sensed),
            self._heard,
            len(heard),
            float(u),
            ctypes.byref(self._dec),
        )
        return self._decision(status)

    def resolve(self, me: int, task: int, x, step: int, decision: Decision, claims) -> Decision:
        """The message round's second phase (Runtime.resolve); claims: (actor, partner, reaction)."""
        claims = list(claims)
        buf = (CClaim * max(1, len(claims)))(*[CClaim(int(a), int(p), int(r)) for a, p, r in claims])
        state = (ctypes.c_uint8 * max(1, len(claims)))()
        d = self._dec
        d.task, d.reaction, d.object, d.object_kind = (
            decision.task,
            decision.reaction,
            decision.object,
            decision.object_kind,
        )
        d.partner, d.partner_task = decision.partner, decision.partner_task
        c = decision.command
        d.command = CCommand((ctypes.c_double * 3)(*c.velocity), c.D, c.D_act, c.sigma, c.r_e)
        status = self.lib.adrs_resolve(
            me, task, self._fill(self._x0, x), step, buf, len(claims), state, ctypes.byref(self._dec)
        )
        return self._decision(status)

    def retarget(self, task: int, reaction: int, kind_now: int, x, step: int, u2: float) -> Decision:
        status = self.lib.adrs_retarget(
            task, reaction, kind_now, self._fill(self._x0, x), step, float(u2), ctypes.byref(self._dec)
        )
        return self._decision(status)

    def stream(self, seed: int, step: int, robot: int) -> int:
        return int(self.lib.adrs_stream(seed, step, robot))

    def uniform(self, state: int) -> tuple[float, int]:
        s = ctypes.c_uint64(state)
        return self.lib.adrs_uniform(ctypes.byref(s)), s.value

    def normal(self, state: int) -> tuple[float, int]:
        s = ctypes.c_uint64(state)
        return self.lib.adrs_normal(ctypes.byref(s)), s.value


def compile_policy(policy, directory: str | os.PathLike, extra_sources: tuple[Path, ...] = ()) -> NativeRuntime:
    """Export ``policy`` (Policy or RobotProgram) as C into ``directory``, compile it (with
    ``extra_sources``) into ``directory/libadrs_policy.so`` and load it."""
    program = policy if isinstance(policy, RobotProgram) else program_of(policy)
    directory = Path(directory)
    export_c(program, directory, overwrite=True)
    lib = compile_shared(
        [directory / SOURCE, *extra_sources], directory / "libadrs_policy.so", extra=("-I", str(directory))
    )
    return NativeRuntime(lib, program)
