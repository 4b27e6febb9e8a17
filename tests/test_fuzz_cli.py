"""Property-based CLI argument lists: wrong types, non-finite, huge, empty, unknown keys, broken
expressions, repeated flags, for ``validate``, ``info``, ``run`` and ``compare``.

Every outcome must be exit 0 with a valid output (a Result with finite values for ``run``), or
exit 1/2 with one error line on stderr (``validate``: one line per problem, each naming the
file): never a traceback, a "bug" report, a NaN Result or a hang (each example runs under a
SIGALRM limit). Derandomized, so CI tries the same examples every time; ``OUTCOMES`` counts what
they gave.
"""

from __future__ import annotations

import collections
import signal

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from adrswarm.cli import main
from adrswarm.result import load_result

LIMIT = 30  # seconds per example: a hang fails the test
OUTCOMES: collections.Counter = collections.Counter()

BAD = [
    "nan", "inf", "-inf", "1e308", "-1", "0", "1.5", "1e20", "abc", "", "[]", '"par9"', "{}", "sin(x",
    "1/0", "10**10**10", "__import__('os')", "x" * 500, "99999999999",
]  # fmt: skip
PARAMS = ["v", "D", "k", "dt", "t_end", "n_robots", "params", "output_every", "flowers_per_plant", "bogus", ""]
OPTIONS = ["method", "fv.refine", "fv.courant", "fv.dt", "fv.advection", "h", "encounter", "r_sim", "rtol", "nope"]

assignment = st.builds(lambda k, v: f"{k}={v}", st.sampled_from(PARAMS), st.sampled_from(BAD + ["3", '"par2"']))
option = st.builds(lambda k, v: f"{k}={v}", st.sampled_from(OPTIONS), st.sampled_from(BAD + ['"flux"', "2"]))
extra = st.one_of(
    st.tuples(st.just("-p"), assignment),
    st.tuples(st.just("-O"), option),
    st.tuples(st.just("--seed"), st.sampled_from(BAD + ["7"])),
    st.tuples(st.just("--model"), st.sampled_from(["wellmixed", "macro", "bogus", ""])),
)
command = st.tuples(
    st.sampled_from(["validate", "info", "run", "compare"]),
    st.sampled_from(["pollination", "pollination", "examples/foraging.toml", "nonexistent.toml", "foraging"]),
    st.lists(extra, max_size=4) | st.tuples(st.just(("--bogus-flag", "1"))).map(list),
)


class _Timeout(Exception):
    pass


def _alarm(signum, frame):
    raise _Timeout


@settings(
    max_examples=80,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(command)
def test_random_command_lines_end_cleanly(tmp_path_factory, monkeypatch, cmd):
    name, scenario, extras = cmd
    root = tmp_path_factory.mktemp("cli")
    monkeypatch.chdir(__import__("pathlib").Path(__file__).resolve().parent.parent)
    out = root / "out.nc"
    args = [name]
    if name == "compare":
        args += [scenario or "x.nc", str(out)]
    else:
        args.append(scenario)
    if name == "run":
        # well-mixed unless the draw picks a model: keeps every example cheap
        args += ["--out", str(out), "--model", "wellmixed", "--no-progress"]
    for flag, value in extras:
        if name in ("validate", "info", "compare") and flag in ("--seed", "--model", "-O"):
            continue
        args += [flag, value]
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(LIMIT)
    try:
        result = CliRunner().invoke(main, args, catch_exceptions=True)
    except _Timeout:
        pytest.fail(f"hang: adrswarm {' '.join(args)}")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    text = result.output + (result.stderr if result.stderr_bytes is not None else "")
    assert "Traceback" not in text, args
    assert "bug in adrswarm" not in text, (args, text)
    assert not isinstance(result.exception, _Timeout), args
    if result.exit_code == 0:
        OUTCOMES["ok"] += 1
        if name == "run":
            ds = load_result(out)
            assert np.all(np.isfinite(ds["concentration"].values)), args
            assert np.all(np.isfinite(ds["mass"].values)), args
    else:
        assert result.exit_code in (1, 2), (args, result.exit_code, text)
        lines = [line for line in result.stderr.splitlines() if line.strip()]
        if name == "validate" and result.exit_code == 1:  # a validator lists every problem, one line each
            assert lines and all(line.startswith(f"{scenario}: ") for line in lines), (args, text)
        else:
            assert len(lines) == 1, (args, text)
        OUTCOMES[f"exit {result.exit_code}"] += 1


def test_zz_report_outcomes():
    """Prints what the examples gave (run after the property test)."""
    print(dict(OUTCOMES))
