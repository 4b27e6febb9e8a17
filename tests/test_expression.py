import numpy as np
import pytest

from adrswarm.expression import Expression, ExpressionError, eval_program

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
]


@pytest.mark.parametrize("text", UNSAFE)
def test_unsafe_or_invalid_text_is_rejected(text):
    with pytest.raises(ExpressionError):
        Expression.parse(text)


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


def test_constants_fold():
    assert Expression.parse("2 * pi * 0 + 3").constant == 3.0
    assert Expression.parse(4).is_constant
