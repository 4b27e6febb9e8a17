r"""Safe arithmetic expressions of the coordinates: parsing, evaluation, derivatives, bytecode.

User text such as ``"8.2 * (1 - 0.1 * sin(y))"`` is parsed with :mod:`ast` and only a whitelist
of nodes is accepted (numbers, the variables ``x, y, z, t``, ``+ - * / **``, unary minus and a
fixed set of functions). Nothing is ever passed to ``eval``. A parsed :class:`Expression` can be
evaluated on numpy arrays, differentiated symbolically (for the divergence of a velocity field),
and compiled to a small postfix program that numba kernels evaluate (:func:`eval_program`).
"""

from __future__ import annotations

import ast
import math
from dataclasses import dataclass

import numba
import numpy as np

__all__ = ["Expression", "ExpressionError", "VARIABLES", "FUNCTIONS", "eval_program"]

VARIABLES = ("x", "y", "z", "t")
CONSTANTS = {"pi": math.pi, "e": math.e}
FUNCTIONS = ("sin", "cos", "tan", "exp", "log", "sqrt", "tanh", "abs", "sign", "atan2")
_MAX_LENGTH = 2000

# Postfix opcodes shared with the numba evaluator.
OP_CONST, OP_VAR, OP_ADD, OP_SUB, OP_MUL, OP_DIV, OP_POW, OP_NEG = range(8)
_FUNC_OPS = {name: 8 + i for i, name in enumerate(FUNCTIONS)}
_BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}


class ExpressionError(ValueError):
    """An expression that is not valid, safe arithmetic of x, y, z, t."""


# A node is a tuple: ("c", value) | ("v", name) | (op, a, b) | ("neg", a) | ("f", name, *args)


def _convert(node: ast.AST, text: str) -> tuple:
    if isinstance(node, ast.Constant) and type(node.value) in (int, float):
        return ("c", float(node.value))
    if isinstance(node, ast.Name):
        if node.id in VARIABLES:
            return ("v", node.id)
        if node.id in CONSTANTS:
            return ("c", CONSTANTS[node.id])
        raise ExpressionError(f"unknown name {node.id!r} in {text!r}; allowed variables are {', '.join(VARIABLES)}")
    if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
        return (_BINOPS[type(node.op)], _convert(node.left, text), _convert(node.right, text))
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        inner = _convert(node.operand, text)
        return ("neg", inner) if isinstance(node.op, ast.USub) else inner
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and not node.keywords:
        name = node.func.id
        if name not in FUNCTIONS:
            raise ExpressionError(f"function {name!r} is not allowed in {text!r}; allowed: {', '.join(FUNCTIONS)}")
        n_args = 2 if name == "atan2" else 1
        if len(node.args) != n_args:
            raise ExpressionError(f"{name}() takes {n_args} argument(s) in {text!r}")
        return ("f", name, *(_convert(a, text) for a in node.args))
    if isinstance(node, ast.Call):
        raise ExpressionError(f"only calls of the functions {', '.join(FUNCTIONS)} are allowed in {text!r}")
    if isinstance(node, ast.Attribute):
        raise ExpressionError(f"attribute access ('.{node.attr}') is not allowed in {text!r}")
    raise ExpressionError(
        f"{type(node).__name__} is not allowed in {text!r}: only numbers, x, y, z, t, "
        f"+ - * / **, and the functions {', '.join(FUNCTIONS)}"
    )


def _is_const(n: tuple, value: float | None = None) -> bool:
    return n[0] == "c" and (value is None or n[1] == value)


def _simplify(n: tuple) -> tuple:
    """Fold constants and drop multiplications by 0 and 1, so derivatives stay small."""
    kind = n[0]
    if kind in ("c", "v"):
        return n
    if kind == "neg":
        a = _simplify(n[1])
        return ("c", -a[1]) if _is_const(a) else ("neg", a)
    if kind == "f":
        args = tuple(_simplify(a) for a in n[2:])
        if all(_is_const(a) for a in args):
            return ("c", float(_eval_tree(("f", n[1], *args), {})))
        return ("f", n[1], *args)
    a, b = _simplify(n[1]), _simplify(n[2])
    if _is_const(a) and _is_const(b):
        return ("c", float(_eval_tree((kind, a, b), {})))
    if kind == "+":
        if _is_const(a, 0.0):
            return b
        if _is_const(b, 0.0):
            return a
    elif kind == "-":
        if _is_const(b, 0.0):
            return a
        if _is_const(a, 0.0):
            return ("neg", b)
    elif kind == "*":
        if _is_const(a, 0.0) or _is_const(b, 0.0):
            return ("c", 0.0)
        if _is_const(a, 1.0):
            return b
        if _is_const(b, 1.0):
            return a
    elif kind == "/":
        if _is_const(a, 0.0):
            return ("c", 0.0)
        if _is_const(b, 1.0):
            return a
    elif kind == "**":
        if _is_const(b, 1.0):
            return a
        if _is_const(b, 0.0):
            return ("c", 1.0)
    return (kind, a, b)


def _diff(n: tuple, var: str) -> tuple:
    kind = n[0]
    if kind == "c":
        return ("c", 0.0)
    if kind == "v":
        return ("c", 1.0 if n[1] == var else 0.0)
    if kind == "neg":
        return ("neg", _diff(n[1], var))
    if kind in ("+", "-"):
        return (kind, _diff(n[1], var), _diff(n[2], var))
    if kind == "*":
        a, b = n[1], n[2]
        return ("+", ("*", _diff(a, var), b), ("*", a, _diff(b, var)))
    if kind == "/":
        a, b = n[1], n[2]
        num = ("-", ("*", _diff(a, var), b), ("*", a, _diff(b, var)))
        return ("/", num, ("**", b, ("c", 2.0)))
    if kind == "**":
        a, b = n[1], n[2]
        if _is_const(_simplify(b)):
            p = _simplify(b)[1]
            return ("*", ("*", ("c", p), ("**", a, ("c", p - 1.0))), _diff(a, var))
        inner = ("+", ("*", _diff(b, var), ("f", "log", a)), ("/", ("*", b, _diff(a, var)), a))
        return ("*", n, inner)
    # functions
    name, args = n[1], n[2:]
    a = args[0]
    da = _diff(a, var)
    outer = {
        "sin": lambda: ("f", "cos", a),
        "cos": lambda: ("neg", ("f", "sin", a)),
        "tan": lambda: ("/", ("c", 1.0), ("**", ("f", "cos", a), ("c", 2.0))),
        "exp": lambda: n,
        "log": lambda: ("/", ("c", 1.0), a),
        "sqrt": lambda: ("/", ("c", 0.5), n),
        "tanh": lambda: ("-", ("c", 1.0), ("**", n, ("c", 2.0))),
        "abs": lambda: ("f", "sign", a),
        "sign": lambda: ("c", 0.0),
    }
    if name == "atan2":  # atan2(a, b) = angle of (b, a)
        b = args[1]
        num = ("-", ("*", b, da), ("*", a, _diff(b, var)))
        return ("/", num, ("+", ("**", a, ("c", 2.0)), ("**", b, ("c", 2.0))))
    return ("*", outer[name](), da)


_NP_FUNCS = {
    "sin": np.sin,
    "cos": np.cos,
    "tan": np.tan,
    "exp": np.exp,
    "log": np.log,
    "sqrt": np.sqrt,
    "tanh": np.tanh,
    "abs": np.abs,
    "sign": np.sign,
    "atan2": np.arctan2,
}


def _eval_tree(n: tuple, env: dict):
    kind = n[0]
    if kind == "c":
        return n[1]
    if kind == "v":
        return env[n[1]]
    if kind == "neg":
        return -_eval_tree(n[1], env)
    if kind == "f":
        return _NP_FUNCS[n[1]](*(_eval_tree(a, env) for a in n[2:]))
    a, b = _eval_tree(n[1], env), _eval_tree(n[2], env)
    if kind == "+":
        return a + b
    if kind == "-":
        return a - b
    if kind == "*":
        return a * b
    if kind == "/":
        return a / b
    return a**b


def _to_program(n: tuple, ops: list[int], args: list[int], consts: list[float]) -> None:
    kind = n[0]
    if kind == "c":
        ops.append(OP_CONST)
        args.append(len(consts))
        consts.append(n[1])
    elif kind == "v":
        ops.append(OP_VAR)
        args.append(VARIABLES.index(n[1]))
    elif kind == "neg":
        _to_program(n[1], ops, args, consts)
        ops.append(OP_NEG)
        args.append(0)
    elif kind == "f":
        for a in n[2:]:
            _to_program(a, ops, args, consts)
        ops.append(_FUNC_OPS[n[1]])
        args.append(0)
    else:
        _to_program(n[1], ops, args, consts)
        _to_program(n[2], ops, args, consts)
        ops.append({"+": OP_ADD, "-": OP_SUB, "*": OP_MUL, "/": OP_DIV, "**": OP_POW}[kind])
        args.append(0)


def _depth(n: tuple) -> int:
    if n[0] in ("c", "v"):
        return 1
    children = n[1:] if n[0] != "f" else n[2:]
    return 1 + max(_depth(c) for c in children if isinstance(c, tuple))


@dataclass(frozen=True)
class Expression:
    """A validated arithmetic expression of ``x, y, z, t``; ``text`` is kept for serialising."""

    text: str
    tree: tuple

    @classmethod
    def parse(cls, text: str | float | int) -> Expression:
        if isinstance(text, (int, float)) and not isinstance(text, bool):
            return cls(repr(float(text)), ("c", float(text)))
        if not isinstance(text, str):
            raise ExpressionError(f"expected a number or an expression string, got {text!r}")
        if len(text) > _MAX_LENGTH:
            raise ExpressionError(f"expression longer than {_MAX_LENGTH} characters")
        try:
            parsed = ast.parse(text.strip(), mode="eval")
        except SyntaxError as exc:
            raise ExpressionError(f"cannot parse {text!r}: {exc.msg}") from None
        tree = _simplify(_convert(parsed.body, text))
        if _depth(tree) > 64:
            raise ExpressionError(f"{text!r} is nested too deeply (more than 64 levels)")
        return cls(text, tree)

    @property
    def is_constant(self) -> bool:
        return self.tree[0] == "c"

    @property
    def constant(self) -> float:
        if not self.is_constant:
            raise ExpressionError(f"{self.text!r} is not a constant")
        return float(self.tree[1])

    def variables(self) -> set[str]:
        found: set[str] = set()

        def walk(n: tuple) -> None:
            if n[0] == "v":
                found.add(n[1])
            elif n[0] != "c":
                for c in n[1:]:
                    if isinstance(c, tuple):
                        walk(c)

        walk(self.tree)
        return found

    @staticmethod
    def sum(terms: list[Expression]) -> Expression:
        """The simplified sum of several expressions."""
        tree = terms[0].tree
        for term in terms[1:]:
            tree = ("+", tree, term.tree)
        return Expression(" + ".join(f"({t.text})" for t in terms), _simplify(tree))

    def derivative(self, var: str) -> Expression:
        """Symbolic partial derivative with respect to ``var``."""
        tree = _simplify(_diff(self.tree, var))
        return Expression(f"d({self.text})/d{var}", tree)

    def __call__(self, points: np.ndarray, t: float = 0.0) -> np.ndarray:
        """Evaluate at points of shape [n, d] (columns x, y, z); returns shape [n]."""
        points = np.atleast_2d(np.asarray(points, dtype=np.float64))
        env = {name: points[:, i] for i, name in enumerate(VARIABLES[: points.shape[1]])}
        env["t"] = float(t)
        with np.errstate(all="ignore"):
            value = _eval_tree(self.tree, env)
        return np.broadcast_to(np.asarray(value, dtype=np.float64), (points.shape[0],)).copy()

    def program(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Postfix bytecode ``(ops int64[n], args int64[n], consts float64[m])``."""
        ops: list[int] = []
        args: list[int] = []
        consts: list[float] = []
        _to_program(self.tree, ops, args, consts)
        return (
            np.array(ops, dtype=np.int64),
            np.array(args, dtype=np.int64),
            np.array(consts + [0.0], dtype=np.float64),
        )


@numba.njit(cache=True, nogil=True)
def eval_program(ops, args, consts, q, t, stack):
    """Evaluate a postfix program at one point ``q`` [d] and time ``t``; ``stack`` is scratch [>= len(ops)]."""
    sp = 0
    d = q.shape[0]
    for i in range(ops.shape[0]):
        op = ops[i]
        if op == OP_CONST:
            stack[sp] = consts[args[i]]
            sp += 1
        elif op == OP_VAR:
            j = args[i]
            stack[sp] = t if j == 3 else (q[j] if j < d else 0.0)
            sp += 1
        elif op == OP_NEG:
            stack[sp - 1] = -stack[sp - 1]
        elif op <= OP_POW:
            b = stack[sp - 1]
            a = stack[sp - 2]
            sp -= 1
            if op == OP_ADD:
                stack[sp - 1] = a + b
            elif op == OP_SUB:
                stack[sp - 1] = a - b
            elif op == OP_MUL:
                stack[sp - 1] = a * b
            elif op == OP_DIV:
                stack[sp - 1] = a / b
            else:
                stack[sp - 1] = a**b
        elif op == 17:  # atan2, the only binary function
            b = stack[sp - 1]
            a = stack[sp - 2]
            sp -= 1
            stack[sp - 1] = np.arctan2(a, b)
        else:
            a = stack[sp - 1]
            if op == 8:
                r = np.sin(a)
            elif op == 9:
                r = np.cos(a)
            elif op == 10:
                r = np.tan(a)
            elif op == 11:
                r = np.exp(a)
            elif op == 12:
                r = np.log(a)
            elif op == 13:
                r = np.sqrt(a)
            elif op == 14:
                r = np.tanh(a)
            elif op == 15:
                r = abs(a)
            else:
                r = np.sign(a)
            stack[sp - 1] = r
    return stack[0]
