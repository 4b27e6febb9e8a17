r"""Safe arithmetic expressions of the coordinates: parsing, evaluation, derivatives, bytecode.

User text such as ``"8.2 * (1 - 0.1 * sin(y))"`` is parsed with :mod:`ast` and only a whitelist
of nodes is accepted (numbers, the variables ``x, y, z, t``, the constants ``pi, e``,
``+ - * / **``, signs, the comparisons ``< <= > >=`` and a fixed set of functions). Nothing is
ever passed to ``eval``. A comparison is 1.0 where it holds and 0.0 elsewhere (a chain
``0 < y < 20`` is the product of its links), so step functions such as a rate that is high only
in a region, ``2.0 * (y < 20)``, or from a time on, ``0.5 * (t >= 60)``, are plain arithmetic.

Fields given as data (:class:`adrswarm.tables.Table`) enter expressions by name: parsed with
``tables={"wind_u": table}``, the name ``wind_u`` reads the table at the point's own coordinates
and time (its axes say which), so tables combine with arithmetic (``"wind_u + 0.5"``,
``"2 * krow"``), are differentiated cell by cell, and compile into both bytecode forms with the
table's data among the constants (:data:`OP_TABLE`, :func:`adrswarm.interpreter.packed_at`).

Parsing refuses, never crashes: every failure is one :class:`ExpressionError` whose one-line
message names the text and what is allowed. Limits come first: the text is at most
``MAX_LENGTH`` characters, :func:`ast.parse`'s own recursion or memory errors are caught, and an
iterative walk bounds the nesting to ``MAX_DEPTH`` levels before any recursive step runs, so
every later recursion (conversion, folding, derivatives, evaluation) is bounded.

Constant parts are folded at parse time with float64 arithmetic that cannot raise. A fold
whose value is not finite (``1/0``, ``10**10**10``, ``(-1)**0.5``, ``log(0)``) refuses the
expression, naming the constant part and why: it would be the same non-finite value at every
point and time. Folds inside derived trees (derivatives, sums) are left unfolded instead when not
finite, so they are evaluated at run time like any other term; :mod:`adrswarm.probe` finds
where an expression is not finite over a scenario's domain and run.

A parsed :class:`Expression` is evaluated on numpy arrays, differentiated symbolically (for the
divergence of a velocity field), and compiled for numba kernels in two forms: a postfix program
evaluated at one point (:meth:`Expression.program`) and register code evaluated over a block of
points at once (:class:`BlockProgram`), which amortises the dispatch per instruction over the
block. Their numba interpreters live in :mod:`adrswarm.interpreter`, so that reading and
checking expressions (and ``import adrswarm.scenario``) never imports numba.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from adrswarm.tables import Table

__all__ = [
    "Expression",
    "padded_programs",
    "ExpressionError",
    "VARIABLES",
    "FUNCTIONS",
    "MAX_LENGTH",
    "MAX_DEPTH",
    "BlockProgram",
    "N_AXES",
]

VARIABLES = ("x", "y", "z", "t")
CONSTANTS = {"pi": math.pi, "e": math.e}
FUNCTIONS = ("sin", "cos", "tan", "exp", "log", "sqrt", "tanh", "abs", "sign", "atan2")
MAX_LENGTH = 2000  # characters of text
MAX_DEPTH = 64  # nested levels: each number, name, operator, sign and call is one
_ALLOWED = (
    f"allowed: numbers, the variables {', '.join(VARIABLES)}, the constants {', '.join(CONSTANTS)}, "
    f"+ - * / ** and signs, the comparisons < <= > >= (1 where true, 0 where false), and the functions "
    f"{', '.join(FUNCTIONS)}; and the names of tables the scenario declares"
)

# Opcodes shared with the numba evaluators (postfix programs and block code).
OP_CONST, OP_VAR, OP_ADD, OP_SUB, OP_MUL, OP_DIV, OP_POW, OP_NEG = range(8)
OP_SIN, OP_COS, OP_TAN, OP_EXP, OP_LOG, OP_SQRT, OP_TANH, OP_ABS, OP_SIGN, OP_ATAN2 = range(8, 18)
OP_LT, OP_LE, OP_GT, OP_GE = range(18, 22)  # comparisons: 1.0 where true, 0.0 where false
OP_TABLE = 22  # a table (a leaf): its packed data starts at consts[arg] (adrswarm.tables.pack)
_FUNC_OPS = {name: 8 + i for i, name in enumerate(FUNCTIONS)}  # in the order of the names above
_BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}
_COMPARE = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">="}
_ARITH_OPS = {
    "+": OP_ADD,
    "-": OP_SUB,
    "*": OP_MUL,
    "/": OP_DIV,
    "**": OP_POW,
    "<": OP_LT,
    "<=": OP_LE,
    ">": OP_GT,
    ">=": OP_GE,
}


class ExpressionError(ValueError):
    """An expression that is not valid, safe arithmetic of x, y, z, t."""


def _show(text: str, limit: int = 60) -> str:
    """``text`` quoted for a one-line message, shortened in the middle when long."""
    text = " ".join(str(text).split())
    if len(text) > limit:
        text = text[: limit // 2] + " ... " + text[-limit // 2 :]
    return repr(text)


# A node is a tuple: ("c", value) | ("v", name) | (op, a, b) | ("neg", a) | ("f", name, *args)
# | ("tab", name, table, derivative axes): a table at the point's coordinates (a leaf)
_LEAVES = ("c", "v", "tab")


def _nesting(tree: ast.AST) -> int:
    """Deepest nesting of expression nodes in ``tree``, by an explicit stack (no recursion)."""
    deepest = 0
    stack = [(tree, 0)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, ast.expr):
            depth += 1
            deepest = max(deepest, depth)
            if depth > MAX_DEPTH:
                return depth  # enough to refuse; the rest need not be walked
        stack.extend((child, depth) for child in ast.iter_child_nodes(node))
    return deepest


def _number(node: ast.Constant, text: str) -> tuple:
    value = node.value
    try:
        v = float(value)
    except OverflowError:
        v = math.inf
    if not math.isfinite(v):
        literal = ast.get_source_segment(text, node) or repr(value)
        raise ExpressionError(f"{_show(text)}: the number {_show(literal, 30)} is too large for a float")
    return ("c", v)


def _convert(node: ast.AST, text: str, tables=None) -> tuple:
    """The node tree of a parsed expression; recursion depth is bounded by ``MAX_DEPTH``;
    ``tables`` maps the names of tables to :class:`~adrswarm.tables.Table`."""
    if isinstance(node, ast.Constant):
        if type(node.value) in (int, float):
            return _number(node, text)
        raise ExpressionError(f"{_show(text)}: the constant {_show(repr(node.value), 30)} is not a number; {_ALLOWED}")
    if isinstance(node, ast.Name):
        if node.id in VARIABLES:
            return ("v", node.id)
        if node.id in CONSTANTS:
            return ("c", CONSTANTS[node.id])
        if tables and node.id in tables:
            return ("tab", node.id, tables[node.id], ())
        raise ExpressionError(f"{_show(text)}: unknown name {node.id!r}; {_ALLOWED}")
    if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
        return (_BINOPS[type(node.op)], _convert(node.left, text, tables), _convert(node.right, text, tables))
    if isinstance(node, ast.Compare):
        for op in node.ops:
            if type(op) not in _COMPARE:
                raise ExpressionError(f"{_show(text)}: the comparison {type(op).__name__} is not allowed; {_ALLOWED}")
        sides = [_convert(n, text, tables) for n in [node.left, *node.comparators]]
        # a chain a < b < c holds where every link holds: the product of the links
        links = [(_COMPARE[type(op)], a, b) for op, a, b in zip(node.ops, sides[:-1], sides[1:])]
        tree = links[0]
        for link in links[1:]:
            tree = ("*", tree, link)
        return tree
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        inner = _convert(node.operand, text, tables)
        return ("neg", inner) if isinstance(node.op, ast.USub) else inner
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and not node.keywords:
        name = node.func.id
        if name not in FUNCTIONS:
            raise ExpressionError(f"{_show(text)}: function {name!r} is not allowed; {_ALLOWED}")
        n_args = 2 if name == "atan2" else 1
        if len(node.args) != n_args:
            raise ExpressionError(f"{_show(text)}: {name}() takes {n_args} argument(s), got {len(node.args)}")
        return ("f", name, *(_convert(a, text, tables) for a in node.args))
    if isinstance(node, ast.Call):
        raise ExpressionError(f"{_show(text)}: only plain calls such as sin(x) are allowed; {_ALLOWED}")
    if isinstance(node, ast.Attribute):
        raise ExpressionError(f"{_show(text)}: attribute access ('.{node.attr}') is not allowed; {_ALLOWED}")
    what = type(node).__name__
    if isinstance(node, (ast.BinOp, ast.UnaryOp)):
        what = f"the operator {type(node.op).__name__}"
    raise ExpressionError(f"{_show(text)}: {what} is not allowed; {_ALLOWED}")


def _is_const(n: tuple, value: float | None = None) -> bool:
    return n[0] == "c" and (value is None or n[1] == value)


def _render(n: tuple, top: bool = True) -> str:
    """Text of a node tree, parenthesised below the top (for messages about constant parts)."""
    kind = n[0]
    if kind == "c":
        text = repr(float(n[1]))
        text = text[:-2] if text.endswith(".0") else text
        return f"({text})" if n[1] < 0 and not top else text
    if kind == "v":
        return n[1]
    if kind == "tab":
        return "".join(f"d/d{a} " for a in n[3]) + n[1]
    if kind == "neg":
        return f"-{_render(n[1], False)}"
    if kind == "f":
        return f"{n[1]}({', '.join(_render(a) for a in n[2:])})"
    text = f"{_render(n[1], False)} {kind} {_render(n[2], False)}"
    return text if top else f"({text})"


def _why(n: tuple, value: float) -> str:
    kind = n[0]
    if kind == "/" and _is_const(n[2], 0.0):
        return "divides by zero"
    if kind == "**" and _is_const(n[1], 0.0) and n[2][1] < 0:
        return "divides by zero (0 to a negative power)"
    if kind == "f" and n[1] == "log" and _is_const(n[2], 0.0):
        return "is -inf (log of 0)"
    if math.isnan(value):
        return "is not a real number (NaN)"
    return f"overflows to {value}"


def _fold(n: tuple, text: str | None) -> tuple:
    """Node n, whose children are all constants, as a constant; when its value is not finite,
    refuse ``text`` (parsing user text) or, with ``text`` None, leave n for run time."""
    with np.errstate(all="ignore"):
        value = float(_eval_tree(n, {}))
    if math.isfinite(value):
        return ("c", value)
    if text is None:
        return n
    raise ExpressionError(
        f"{_show(text)}: its constant part {_show(_render(n), 40)} {_why(n, value)}; "
        "constant parts must be finite numbers"
    )


def _simplify(n: tuple, text: str | None = None) -> tuple:
    """Fold constants (see :func:`_fold` for ``text``) and drop multiplications by 0 and 1, so
    derivatives stay small."""
    kind = n[0]
    if kind in _LEAVES:
        return n
    if kind == "neg":
        a = _simplify(n[1], text)
        return ("c", -a[1]) if _is_const(a) else ("neg", a)
    if kind == "f":
        args = tuple(_simplify(a, text) for a in n[2:])
        node = ("f", n[1], *args)
        return _fold(node, text) if all(_is_const(a) for a in args) else node
    a, b = _simplify(n[1], text), _simplify(n[2], text)
    if _is_const(a) and _is_const(b):
        return _fold((kind, a, b), text)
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
    if kind == "tab":  # the slope of the table's cell; piecewise constant, or twice along one axis: 0
        table = n[2]
        if var not in table.axes or var in n[3] or table.interpolation == "constant":
            return ("c", 0.0)
        if not np.any(np.diff(table.values, axis=table.axes.index(var))):  # flat along var
            return ("c", 0.0)
        return ("tab", n[1], table, tuple(a for a in table.axes if a in n[3] or a == var))
    if kind in _COMPARE.values():  # a step: zero slope wherever it is differentiable
        return ("c", 0.0)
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


_NP_COMPARE = {"<": np.less, "<=": np.less_equal, ">": np.greater, ">=": np.greater_equal}


def _eval_tree(n: tuple, env: dict):
    """Value of a node tree; constants are float64 so that nothing raises (call under
    ``np.errstate(all="ignore")``)."""
    kind = n[0]
    if kind == "c":
        return np.float64(n[1])
    if kind == "v":
        return env[n[1]]
    if kind == "tab":
        return n[2].at(env, n[3])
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
    if kind in _NP_COMPARE:
        return np.where(_NP_COMPARE[kind](a, b), 1.0, 0.0)
    return a**b


def _children(n: tuple) -> tuple:
    if n[0] in _LEAVES:
        return ()
    return n[2:] if n[0] == "f" else n[1:]


def _opcode(n: tuple) -> int:
    kind = n[0]
    if kind == "neg":
        return OP_NEG
    if kind == "f":
        return _FUNC_OPS[n[1]]
    return _ARITH_OPS[kind]


def _to_program(n: tuple, ops: list[int], args: list[int], consts: list[float]) -> None:
    kind = n[0]
    if kind == "c":
        ops.append(OP_CONST)
        args.append(len(consts))
        consts.append(n[1])
        return
    if kind == "v":
        ops.append(OP_VAR)
        args.append(VARIABLES.index(n[1]))
        return
    if kind == "tab":
        ops.append(OP_TABLE)
        args.append(len(consts))
        consts.extend(n[2].packed(n[3]).tolist())
        return
    for child in _children(n):
        _to_program(child, ops, args, consts)
    ops.append(_opcode(n))
    args.append(0)


@dataclass(frozen=True)
class Expression:
    """A validated arithmetic expression of ``x, y, z, t``; ``text`` is kept for serialising."""

    text: str
    tree: tuple

    @classmethod
    def parse(cls, text: str | float | int, tables: dict[str, Table] | None = None) -> Expression:
        """Parse a number or the text of an expression whose names may include those of
        ``tables`` (name -> Table); raises :class:`ExpressionError` only."""
        if isinstance(text, (int, float)) and not isinstance(text, bool):
            try:
                value = float(text)
            except OverflowError:
                value = math.inf
            if not math.isfinite(value):
                raise ExpressionError(f"{_show(repr(text))}: a velocity or rate must be a finite number")
            return cls(repr(value), ("c", value))
        if not isinstance(text, str):
            raise ExpressionError(f"expected a number or an expression string, got {_show(repr(text))}")
        if len(text) > MAX_LENGTH:
            raise ExpressionError(f"{_show(text)} has {len(text)} characters; at most {MAX_LENGTH} are allowed")
        try:
            parsed = ast.parse(text.strip(), mode="eval")
        except SyntaxError as exc:
            raise ExpressionError(f"cannot parse {_show(text)}: {_show(exc.msg, 80)[1:-1]}; {_ALLOWED}") from None
        except (RecursionError, MemoryError, ValueError) as exc:
            # CPython's parser itself gives up on very deep nesting (and on NUL characters).
            reason = "it is nested too deeply" if not isinstance(exc, ValueError) else str(exc)
            raise ExpressionError(f"cannot parse {_show(text)}: {reason}; {_ALLOWED}") from None
        depth = _nesting(parsed.body)
        if depth > MAX_DEPTH:
            raise ExpressionError(
                f"{_show(text)} is nested more than {MAX_DEPTH} levels deep (each number, name, operator, sign "
                f"and call is a level; a sum of n terms is n levels); write it with fewer levels"
            )
        tree = _simplify(_convert(parsed.body, text, tables), text)
        return cls(text, tree)

    @property
    def is_constant(self) -> bool:
        return self.tree[0] == "c"

    @property
    def constant(self) -> float:
        if not self.is_constant:
            raise ExpressionError(f"{_show(self.text)} is not a constant")
        return float(self.tree[1])

    def variables(self) -> set[str]:
        found: set[str] = set()
        stack = [self.tree]
        while stack:
            n = stack.pop()
            if n[0] == "v":
                found.add(n[1])
            elif n[0] == "tab":
                found.update(n[2].axes)
            stack.extend(_children(n))
        return found

    def tables(self) -> dict[str, Table]:
        """The tables the expression reads, by name."""
        found: dict[str, Table] = {}
        stack = [self.tree]
        while stack:
            n = stack.pop()
            if n[0] == "tab":
                found[n[1]] = n[2]
            stack.extend(_children(n))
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
        """Evaluate at points of shape [n, d] (columns x, y, z; axes beyond d read 0, as in the
        kernels); returns float64 [n]. Never raises on values: non-finite results are inf or nan."""
        points = np.atleast_2d(np.asarray(points, dtype=np.float64))
        env = {name: (points[:, i] if i < points.shape[1] else np.float64(0.0)) for i, name in enumerate("xyz")}
        env["t"] = np.float64(t)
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


def padded_programs(expressions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """The postfix programs of ``expressions`` (None: an empty row) as padded arrays, the form
    :func:`adrswarm.interpreter.eval_program` reads row by row: ``(ops int64 [n, L], args int64
    [n, L], consts float64 [n, C], lengths int64 [n], L)``; row i counts its first ``lengths[i]``
    entries and L, C are the longest (at least 1)."""
    programs = [e.program() if e is not None else None for e in expressions]
    n_ops = max([len(p[0]) for p in programs if p is not None] + [1])
    n_consts = max([len(p[2]) for p in programs if p is not None] + [1])
    ops = np.zeros((len(programs), n_ops), dtype=np.int64)
    args = np.zeros((len(programs), n_ops), dtype=np.int64)
    consts = np.zeros((len(programs), n_consts))
    lengths = np.zeros(len(programs), dtype=np.int64)
    for i, p in enumerate(programs):
        if p is not None:
            o, g, c = p
            ops[i, : len(o)], args[i, : len(g)], consts[i, : len(c)] = o, g, c
            lengths[i] = len(o)
    return ops, args, consts, lengths, n_ops


# ---- block code: several expressions evaluated over a block of lanes (points) at once

# An operand is a register row (one value per lane), a constant, or the time t.
K_ROW, K_CONST, K_TIME = 0, 1, 2
N_AXES = 3  # x, y, z: rows 0, 1, 2 hold the lanes' coordinates (zeros beyond the dimension)
# OP_CONST doubles as "move" in block code: dst = operand a (a result that is a leaf).
OP_MOVE = OP_CONST


@dataclass(frozen=True)
class BlockProgram:
    """Register code for :func:`eval_block`: expression ``k`` is instructions
    ``code[start[k]:start[k + 1]]`` and leaves its lanes in row ``N_AXES + k``.

    code : int64 [n_instr, 6], rows ``(op, dst, kind_a, a, kind_b, b)``; kinds are K_ROW (a row
        of the register file), K_CONST (``consts[a]``) or K_TIME; opcodes as :func:`eval_program`.
    start : int64 [n_expr + 1]; consts : float64 [n_consts + 1]; n_rows : rows the register file
        ``float64 [n_rows, lanes]`` needs (coordinates, one result row per expression, scratch,
        and two spare rows last for scalar operands);
    reads : bool [N_AXES], the coordinate rows some instruction reads (the others need not be
        filled). An expression given as None has no instructions (its result row is never written).
    """

    code: np.ndarray
    start: np.ndarray
    consts: np.ndarray
    n_rows: int
    reads: np.ndarray

    @classmethod
    def build(cls, expressions: Sequence[Expression | None]) -> BlockProgram:
        n_out = len(expressions)
        scratch = N_AXES + n_out
        code: list[tuple[int, ...]] = []
        consts: list[float] = []
        start = [0]
        deepest = 0
        tables_read: set[str] = set()

        def emit(n: tuple, depth: int, dst: int | None) -> tuple[int, int]:
            """Operand holding n's lanes; an interior node at ``depth`` writes one of the two scratch
            rows of its level (or dst)."""
            nonlocal deepest
            kind = n[0]
            if kind == "c" and dst is None:
                consts.append(n[1])
                return (K_CONST, len(consts) - 1)
            if kind == "v" and dst is None:
                axis = VARIABLES.index(n[1])
                return (K_TIME, 0) if n[1] == "t" else (K_ROW, axis)
            if kind == "tab":  # a table reads the lanes' coordinates: its data among the constants
                operands = [(K_CONST, len(consts))]
                consts.extend(n[2].packed(n[3]).tolist())
                op = OP_TABLE
                tables_read.update(n[2].axes)
            elif kind in ("c", "v"):  # a leaf as a whole expression: moved into its result row
                operands = [emit(n, depth, None)]
                op = OP_MOVE
            else:
                operands, live = [], depth
                for child in _children(n):
                    operand = emit(child, live, None)
                    operands.append(operand)
                    if operand[0] == K_ROW and operand[1] >= scratch:
                        live += 1  # a scratch row of this level is now taken
                op = _opcode(n)
            if dst is None:
                # Two scratch rows per level: a node never writes the row it reads, so the lane
                # loops need no aliasing fallback.
                dst = scratch + 2 * depth
                if (K_ROW, dst) in operands:
                    dst += 1
                deepest = max(deepest, depth + 1)
            (ka, a), (kb, b) = operands[0], operands[1] if len(operands) > 1 else (K_CONST, 0)
            code.append((op, dst, ka, a, kb, b))
            return (K_ROW, dst)

        for k, expr in enumerate(expressions):
            if expr is not None:
                emit(expr.tree, 0, N_AXES + k)
            start.append(len(code))
        code_array = np.array(code, dtype=np.int64).reshape(-1, 6)
        reads = np.zeros(N_AXES, dtype=np.bool_)
        for kind, row in ((code_array[:, 2], code_array[:, 3]), (code_array[:, 4], code_array[:, 5])):
            reads[row[(kind == K_ROW) & (row < N_AXES)]] = True
        for axis in tables_read - {"t"}:
            reads[VARIABLES.index(axis)] = True
        return cls(
            code=code_array,
            start=np.array(start, dtype=np.int64),
            consts=np.array(consts + [0.0], dtype=np.float64),
            n_rows=scratch + 2 * deepest + 2,
            reads=reads,
        )
