"""The numba interpreters of expression programs (:mod:`adrswarm.expression`): a postfix
program at one point (:func:`eval_program`) and block register code over many points at once
(:func:`eval_block`), sharing one scalar operation (:func:`apply_op`); both give bit-identical
values. Compiled through the one :func:`adrswarm._jit.jit` wrapper."""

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
    OP_TAN,
    OP_TANH,
    OP_VAR,
)

__all__ = ["apply_op", "eval_program", "eval_block"]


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
