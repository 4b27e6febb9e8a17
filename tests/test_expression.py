import math
import string
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from adrswarm.expression import (
    MAX_DEPTH,
    MAX_LENGTH,
    N_AXES,
    BlockProgram,
    Expression,
    ExpressionError,
)
from adrswarm.interpreter import eval_block, eval_program
from adrswarm.probe import first_nonfinite

UNSAFE = [
    "__import__('os').system('true')",
    "x.__class__",
    "(lambda: 1)()",
    "open('f')",
    "[1, 2]",
    "x if y else 1",
    "x; y",
    "exp(x, y)",
    "q + 1",
    "x == 1",
    "(y := 1)",
    "sin(x=1)",
    "sin(*x)",
    "'text'",
    "1j",
    "True",
    "x +",
    "",
    "x\0",
]


@pytest.mark.parametrize("text", UNSAFE)
def test_unsafe_or_invalid_text_is_rejected(text):
    with pytest.raises(ExpressionError):
        Expression.parse(text)


# (text, words the one-line message must contain): every case once crashed with another error
# (RecursionError, OverflowError, ZeroDivisionError, TypeError) or was accepted as non-finite.
REFUSED = [
    ("+".join(["x"] * 1000), f"more than {MAX_DEPTH} levels"),
    ("-" * 1500 + "x", f"more than {MAX_DEPTH} levels"),
    ("sin(" * 100 + "x" + ")" * 100, f"more than {MAX_DEPTH} levels"),
    ("(" * 250 + "x" + ")" * 250, "too many nested parentheses"),  # CPython refuses over 200
    ("x" * (MAX_LENGTH + 1), f"at most {MAX_LENGTH}"),
    ("10**10**10", "overflows"),
    ("2**1024 * x", "overflows"),
    ("exp(1000) + y", "overflows"),
    ("1/0", "1 / 0' divides by zero"),
    ("x + (2 - 2) / 0", "divides by zero"),
    ("0**-1", "divides by zero"),
    ("(-1)**0.5", "not a real number"),
    ("sqrt(-1) * x", "not a real number"),
    ("log(0)", "log of 0"),
    ("1" * 400, "too large for a float"),
    ("1e999 * x", "too large for a float"),
]


@pytest.mark.parametrize("text, words", REFUSED, ids=[t[:20] for t, _ in REFUSED])
def test_refusals_are_one_line_expression_errors_naming_the_text(text, words):
    with pytest.raises(ExpressionError) as info:
        Expression.parse(text)
    message = str(info.value)
    assert "\n" not in message
    assert words in message
    assert repr(text[:10])[:-1] in message or repr(text[:10]).strip("'") in message  # names the text


@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan, 10**400, None, True, [1.0]])
def test_non_finite_or_non_numbers_are_refused(value):
    with pytest.raises(ExpressionError):
        Expression.parse(value)


def test_limits_are_not_refusals_of_reasonable_text():
    # 64 levels exactly is allowed; so is text of the maximum length that is not deep.
    assert Expression.parse("+".join(["x"] * (MAX_DEPTH - 1))).variables() == {"x"}
    wide = "+".join(["(x*y)"] * 8)
    text = "*".join([f"({wide})"] * (MAX_LENGTH // (len(wide) + 3)))
    assert len(text) <= MAX_LENGTH
    Expression.parse(text)


def test_non_finite_folds_in_derived_trees_are_left_for_run_time():
    # The text is finite for moderate x; its derivative's constant part 1e200 * 1e200 is not.
    e = Expression.parse("x * 1e200 * 1e200")
    d = e.derivative("x")
    assert not d.is_constant
    assert np.isinf(d([[1.0, 2.0]])[0])


FIELDS = [
    "8.2 * (1 - 0.1 * sin(y))",
    "x**2 * y - exp(-x) / (1 + y**2)",
    "sqrt(1 + x*x) * tanh(y) + atan2(y, x + 2)",
    "-x + 3",
    "cos(pi * x) * t",
]


@pytest.mark.parametrize("text", FIELDS)
def test_derivative_matches_central_difference(text):
    e = Expression.parse(text)
    rng = np.random.default_rng(0)
    pts = rng.uniform(0.5, 2.0, size=(20, 2))
    for a, var in enumerate("xy"):
        h = 1e-6
        step = np.zeros(2)
        step[a] = h
        fd = (e(pts + step, 0.7) - e(pts - step, 0.7)) / (2 * h)
        np.testing.assert_allclose(e.derivative(var)(pts, 0.7), fd, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("text", FIELDS)
def test_compiled_program_matches_numpy(text):
    e = Expression.parse(text)
    ops, args, consts = e.program()
    stack = np.empty(len(ops) + 1)
    rng = np.random.default_rng(3)
    for q in rng.uniform(0.5, 2.0, size=(10, 2)):
        assert eval_program(ops, args, consts, q, 0.7, stack) == pytest.approx(e(q[None, :], 0.7)[0], rel=1e-12)


BLOCK_CASES = FIELDS + [
    "3.5",
    "x",
    "t",
    "z + 1",  # z reads 0 in 2-D, as in eval_program
    "sin(t) * x",  # a part independent of position
    "t * 2 + 1 / (t + 1)",
    "2 - x",
    "2 / (x + 1)",
    "x ** y + 2 ** x + y ** 3",
    "atan2(1, x) - atan2(x, 2) + abs(x - 1) * sign(y - 1)",
    "log(x) + tan(y) - -y",
    "(x - 1) / (y - 1)",  # 0 / 0 at (1, 1): nan, never an error
]


def _block_values(exprs, pts, t):
    program = BlockProgram.build(exprs)
    regs = np.full((program.n_rows, len(pts) + 3), np.nan)  # lanes past n must not be needed
    regs[:N_AXES] = 0.0
    regs[: pts.shape[1], : len(pts)] = pts.T
    eval_block(program.code, 0, len(program.code), program.consts, t, regs, len(pts))
    return regs[N_AXES : N_AXES + len(exprs), : len(pts)]


def test_block_program_is_bit_identical_to_the_postfix_program():
    exprs = [Expression.parse(text) for text in BLOCK_CASES]
    rng = np.random.default_rng(5)
    pts = np.vstack([rng.uniform(0.2, 3.0, size=(37, 2)), [[1.0, 1.0]]])
    values = _block_values(exprs, pts, 0.7)
    for k, e in enumerate(exprs):
        ops, args, consts = e.program()
        stack = np.empty(len(ops) + 1)
        with np.errstate(all="ignore"):
            expected = np.array(
                [
                    eval_program(ops, args, consts, q, 0.7, stack)
                    if e.text != "(x - 1) / (y - 1)"
                    else (q[0] - 1) / (q[1] - 1)
                    for q in pts
                ]
            )
        np.testing.assert_array_equal(values[k], expected, err_msg=e.text)
        np.testing.assert_allclose(values[k], e(pts, 0.7), rtol=1e-13, err_msg=e.text)
    assert np.isnan(values[-1][-1])  # the division by zero gave nan instead of raising


def test_block_program_skips_absent_expressions_and_reports_rows_read():
    program = BlockProgram.build([None, Expression.parse("y * 2"), None])
    assert list(program.start) == [0, 0, 1, 1]
    assert list(program.reads) == [False, True, False]


def test_constants_fold():
    assert Expression.parse("2 * pi * 0 + 3").constant == 3.0
    assert Expression.parse(4).is_constant


# --------------------------------------------------------------------------- property tests
_ATOMS = st.sampled_from(["x", "y", "z", "t", "pi", "e", "0", "1", "2", "0.5", "1e308", "1e-320", "400", "-1", "q"])
_TEXT = st.text(
    alphabet=string.ascii_letters[:30] + string.digits + "+-*/().,_ e'[]=<>!%&|~^@:;{}\"\\\0\n", max_size=120
)


def _call(name, args):
    return f"{name}({', '.join(args)})"


_EXPRS = st.recursive(
    _ATOMS,
    lambda inner: st.one_of(
        st.tuples(inner, st.sampled_from(["+", "-", "*", "/", "**", "//", "%", "<", "and"]), inner).map(
            lambda p: f"({p[0]} {p[1]} {p[2]})"
        ),
        st.tuples(st.sampled_from(["-", "+", "not ", "~"]), inner).map(lambda p: p[0] + p[1]),
        st.tuples(
            st.sampled_from(["sin", "cos", "tan", "exp", "log", "sqrt", "tanh", "abs", "sign", "atan2", "foo"]),
            st.lists(inner, min_size=0, max_size=3),
        ).map(lambda p: _call(*p)),
        st.tuples(st.integers(1, 2000), inner).map(lambda p: "-" * p[0] + p[1]),
        st.tuples(st.integers(1, 200), inner, st.sampled_from(["+", "*", "**"])).map(
            lambda p: p[2].join([p[1]] * p[0])
        ),
    ),
    max_leaves=40,
)


def _use(e: Expression) -> None:
    """Everything downstream of parsing must work on whatever parsed (values may be inf/nan)."""
    pts = np.array([[0.0, 0.5, 1.0], [2.0, -1.0, 0.0]])
    e(pts, 0.3)
    e.derivative("x")(pts, 0.3)
    first_nonfinite(e, pts[:, :2], [0.0, 1.0])
    _block_values([e], pts[:, :2], 0.3)
    ops, args, consts = e.program()
    assert len(ops) >= 1 and len(consts) >= 1


# The deadline guards against exponential blow-ups (a parse takes well under a millisecond), with
# a wide margin because the test machine is shared.
@settings(max_examples=300, deadline=5000, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(_TEXT, _EXPRS))
def test_any_text_parses_or_raises_expression_error(text):
    try:
        e = Expression.parse(text)
    except ExpressionError as exc:
        assert "\n" not in str(exc)
        return
    _use(e)


def test_reading_a_scenario_never_imports_numba():
    # the algebra (and the scenario it serves) is apart from the numba interpreters (adrswarm.interpreter)
    code = "import sys, adrswarm.scenario, adrswarm.expression; print('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False", out.stdout + out.stderr
