"""The numba interpreters of expression programs (:mod:`adrswarm.expression`): a postfix
program at one point (:func:`eval_program`) and block register code over many points at once
(:func:`eval_block`), sharing one scalar operation (:func:`apply_op`); both give bit-identical
values. A table inside a program (``OP_TABLE``) is read by :func:`packed_at` from the layout
:func:`adrswarm.tables.pack` writes. Compiled through the one :func:`adrswarm._jit.jit` wrapper;
nothing else in the expression and table code imports numba."""

from __future__ import annotations

import numpy as np

from adrswarm._jit import jit
from adrswarm.expression import (
    K_CONST,
    K_ROW,
    OP_ABS,
    OP_ADD,
    OP_ATAN2,
    OP_CONST,
    OP_COS,
    OP_DIV,
    OP_EXP,
    OP_GE,
    OP_GT,
    OP_LE,
    OP_LOG,
    OP_LT,
    OP_MOVE,
    OP_MUL,
    OP_NEG,
    OP_POW,
    OP_SIGN,
    OP_SIN,
    OP_SQRT,
    OP_SUB,
    OP_TABLE,
    OP_TAN,
    OP_TANH,
    OP_VAR,
)

__all__ = ["apply_op", "eval_program", "eval_block", "packed_at", "packed_at_xyzt"]


@jit(inline=True)
def _cell(data, c0, n, u, inv_h):
    """The last node index i <= n - 2 with ``c_i <= u`` (0 below the first node) among the n
    coordinates starting at ``data[c0]``: computed from ``inv_h`` (1 / spacing) on an evenly
    spaced axis, checked against the nodes (rounding), by bisection otherwise."""
    if inv_h > 0.0:
        i = min(max(int((u - data[c0]) * inv_h), 0), n - 2)
        if data[c0 + i] > u and i > 0:
            i -= 1
        elif i < n - 2 and data[c0 + i + 1] <= u:
            i += 1
        return i
    lo, hi = 0, n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if data[c0 + mid] <= u:
            lo = mid
        else:
            hi = mid
    return lo


@jit(inline=True)
def _axis_lookup(data, c0, n, u, constant, derivative, inv_h):
    """Cell index and the weights of nodes i, i + 1 along one axis whose n coordinates start at
    ``data[c0]``, at coordinate u (clamped outside; NaN stays NaN)."""
    if u != u:
        return 0, np.nan, np.nan
    if n == 1 or constant:
        w = 0.0 if derivative else 1.0
        if n == 1 or u < data[c0]:
            return 0, w, 0.0
        if u >= data[c0 + n - 1]:
            return n - 1, w, 0.0
        return _cell(data, c0, n, u, inv_h), w, 0.0
    if u < data[c0]:
        return 0, (0.0 if derivative else 1.0), 0.0
    if u > data[c0 + n - 1]:
        return n - 2, 0.0, (0.0 if derivative else 1.0)
    lo = _cell(data, c0, n, u, inv_h)
    h = data[c0 + lo + 1] - data[c0 + lo]
    if derivative:
        return lo, -1.0 / h, 1.0 / h
    f = (u - data[c0 + lo]) / h
    return lo, 1.0 - f, f


@jit(inline=True)
def packed_at_xyzt(data, base, x, y, z, t):
    """The packed table (:func:`adrswarm.tables.pack`) at ``data[base:]``, at point (x, y, z) and time t."""
    na = int(data[base])
    constant = data[base + 1 + 4 * na] != 0.0
    c0 = base + 2 + 4 * na
    size = 1
    for a in range(na):
        size *= int(data[base + 1 + na + a])
    # per axis (up to four, unused ones inert): cell, weights, stride in the values
    i0 = i1 = i2 = i3 = 0
    a0 = a1 = a2 = a3 = 1.0
    b0 = b1 = b2 = b3 = 0.0
    s0 = s1 = s2 = s3 = 0
    stride = size
    for a in range(na):
        code = int(data[base + 1 + a])
        n = int(data[base + 1 + na + a])
        deriv = data[base + 1 + 2 * na + a] != 0.0
        u = x if code == 0 else (y if code == 1 else (z if code == 2 else t))
        i, w0, w1 = _axis_lookup(data, c0, n, u, constant, deriv, data[base + 1 + 3 * na + a])
        stride //= n
        if a == 0:
            i0, a0, b0, s0 = i, w0, w1, stride
        elif a == 1:
            i1, a1, b1, s1 = i, w0, w1, stride
        elif a == 2:
            i2, a2, b2, s2 = i, w0, w1, stride
        else:
            i3, a3, b3, s3 = i, w0, w1, stride
        c0 += n
    v0 = c0 + i0 * s0 + i1 * s1 + i2 * s2 + i3 * s3
    total = 0.0
    for k0 in range(2):
        w_0 = b0 if k0 else a0
        if w_0 == 0.0:
            continue
        for k1 in range(2):
            w_1 = w_0 * (b1 if k1 else a1)
            if w_1 == 0.0:
                continue
            for k2 in range(2):
                w_2 = w_1 * (b2 if k2 else a2)
                if w_2 == 0.0:
                    continue
                for k3 in range(2):
                    w_3 = w_2 * (b3 if k3 else a3)
                    if w_3 == 0.0:
                        continue
                    total += w_3 * data[v0 + k0 * s0 + k1 * s1 + k2 * s2 + k3 * s3]
    return total


@jit(inline=True)
def packed_at(data, base, q, t):
    """:func:`packed_at_xyzt` at point q float64 [d] (axes beyond d read 0)."""
    d = q.shape[0]
    return packed_at_xyzt(data, base, q[0] if d > 0 else 0.0, q[1] if d > 1 else 0.0, q[2] if d > 2 else 0.0, t)


@jit(inline=True)
def apply_op(op, a, b):
    """The scalar value of opcode ``op`` (arithmetic or function) on a (and b for binary ones)."""
    if op == OP_ADD:
        return a + b
    if op == OP_SUB:
        return a - b
    if op == OP_MUL:
        return a * b
    if op == OP_DIV:
        return a / b
    if op == OP_POW:
        return a**b
    if op == OP_NEG:
        return -a
    if op == OP_SIN:
        return np.sin(a)
    if op == OP_COS:
        return np.cos(a)
    if op == OP_TAN:
        return np.tan(a)
    if op == OP_EXP:
        return np.exp(a)
    if op == OP_LOG:
        return np.log(a)
    if op == OP_SQRT:
        return np.sqrt(a)
    if op == OP_TANH:
        return np.tanh(a)
    if op == OP_ABS:
        return abs(a)
    if op == OP_SIGN:
        return np.sign(a)
    if op == OP_LT:
        return 1.0 if a < b else 0.0
    if op == OP_LE:
        return 1.0 if a <= b else 0.0
    if op == OP_GT:
        return 1.0 if a > b else 0.0
    if op == OP_GE:
        return 1.0 if a >= b else 0.0
    return np.arctan2(a, b)


@jit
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
        elif op == OP_TABLE:
            stack[sp] = packed_at(consts, args[i], q, t)
            sp += 1
        elif op <= OP_POW or op >= OP_ATAN2:
            b = stack[sp - 1]
            sp -= 1
            stack[sp - 1] = apply_op(op, stack[sp - 1], b)
        else:
            stack[sp - 1] = apply_op(op, stack[sp - 1], 0.0)
    return stack[0]


@jit(inline=True)
def _operand(regs, kind, index, consts, t, n, spare):
    """The lanes of an operand: its register row, or row ``spare`` filled with its scalar value."""
    if kind == K_ROW:
        return regs[index]
    row = regs[spare]
    v = consts[index] if kind == K_CONST else t
    for j in range(n):
        row[j] = v
    return row


@jit(error_model="numpy")
def eval_block(code, lo, hi, consts, t, regs, n):
    """Run instructions ``code[lo:hi]`` of a :class:`BlockProgram` on lanes ``0 .. n - 1`` of the
    register file ``regs`` float64 [n_rows, >= n] at time ``t``; rows 0-2 must hold the lanes'
    coordinates. Division by zero gives inf or nan as in numpy (error_model="numpy").

    Each instruction is one loop over the lanes, so the dispatch on its opcode is paid once per
    block. A scalar operand (a constant, t) is spread over one of the program's two spare rows
    first, so every instruction is a loop over rows; + - * / (vectorised by LLVM), sin and cos
    have their own loops, the rest go through :func:`apply_op`, the same scalar code as
    :func:`eval_program`.
    """
    spare = regs.shape[0] - 2
    for k in range(lo, hi):
        op, dst, ka, ia, kb, ib = code[k, 0], code[k, 1], code[k, 2], code[k, 3], code[k, 4], code[k, 5]
        out = regs[dst]
        if op == OP_MOVE and ka != K_ROW:  # a constant or t as a whole expression: fill its row
            _operand(regs, ka, ia, consts, t, n, dst)
            continue
        if op == OP_TABLE:  # the table at each lane's coordinates (rows 0-2)
            for j in range(n):
                out[j] = packed_at_xyzt(consts, ia, regs[0, j], regs[1, j], regs[2, j], t)
            continue
        a = _operand(regs, ka, ia, consts, t, n, spare)
        binary = (OP_ADD <= op <= OP_POW) or op >= OP_ATAN2
        b = _operand(regs, kb, ib, consts, t, n, spare + 1) if binary else a
        if op == OP_MOVE:
            for j in range(n):
                out[j] = a[j]
        elif op == OP_ADD:
            for j in range(n):
                out[j] = a[j] + b[j]
        elif op == OP_SUB:
            for j in range(n):
                out[j] = a[j] - b[j]
        elif op == OP_MUL:
            for j in range(n):
                out[j] = a[j] * b[j]
        elif op == OP_DIV:
            for j in range(n):
                out[j] = a[j] / b[j]
        elif op == OP_SIN:  # the commonest functions of fields skip apply_op's dispatch
            for j in range(n):
                out[j] = np.sin(a[j])
        elif op == OP_COS:
            for j in range(n):
                out[j] = np.cos(a[j])
        else:
            for j in range(n):
                out[j] = apply_op(op, a[j], b[j])
