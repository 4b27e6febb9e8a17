"""The numba interpreters of expression programs (:mod:`adrswarm.expression`): a postfix
program at one point (:func:`eval_program`) and block register code over many points at once
(:func:`eval_block`), sharing one scalar operation (:func:`apply_op`); both give bit-identical
values. A table inside a program (``OP_TABLE``) is read by :func:`packed_at` from the layout
:func:`adrswarm.tables.pack` writes. Compiled through the one :func:`adrswarm._jit.jit` wrapper;
nothing else in the expression and table code imports numba.

Compile time: the point lookup (:func:`packed_at`, :func:`packed_at_xyzt`, :func:`_slot`,
:func:`_axis_lookup`) and :func:`apply_op` are real calls, not inlined at numba IR level:
inlining them into :func:`eval_program` cost 30 CPU s of compilation in every scenario (FV and
micro compile it even when every rate is a constant), 4.7-5.6 s as calls, for about 10 % more
time per point lookup. The helpers that take a function as an argument (``cell``, ``axis``) and
the per-lane corner sum stay inlined (a function argument must be inlined to be cached)."""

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

__all__ = ["apply_op", "eval_program", "eval_block", "packed_at", "packed_at_xyzt", "packed_block"]


@jit(inline=True)
def _cell_even(data, c0, n, u, inv_h):
    """The last node index i <= n - 2 with ``c_i <= u`` (0 below the first node) among the n
    evenly spaced coordinates starting at ``data[c0]``: computed from ``inv_h`` (1 / spacing),
    checked against the nodes (rounding)."""
    i = min(max(int((u - data[c0]) * inv_h), 0), n - 2)
    if data[c0 + i] > u and i > 0:
        i -= 1
    elif i < n - 2 and data[c0 + i + 1] <= u:
        i += 1
    return i


@jit(inline=True)
def _cell(data, c0, n, u, inv_h):
    """:func:`_cell_even` on an evenly spaced axis (``inv_h > 0``), by bisection otherwise."""
    if inv_h > 0.0:
        return _cell_even(data, c0, n, u, inv_h)
    lo, hi = 0, n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if data[c0 + mid] <= u:
            lo = mid
        else:
            hi = mid
    return lo


@jit(inline=True)
def _axis_even_linear(data, c0, n, u, constant, derivative, inv_h):
    """:func:`_axis_with` on an evenly spaced axis of a linear table: cell and weight from one
    product (``constant`` is not read)."""
    if u != u:
        return 0, np.nan, np.nan
    f = (u - data[c0]) * inv_h
    if f < 0.0:
        return 0, (0.0 if derivative else 1.0), 0.0
    if f > n - 1.0:
        return n - 2, 0.0, (0.0 if derivative else 1.0)
    i = min(int(f), n - 2)
    if derivative:
        return i, -inv_h, inv_h
    w1 = f - i
    return i, 1.0 - w1, w1


@jit(inline=True)
def _axis_with(cell, data, c0, n, u, constant, derivative, inv_h):
    """Cell index and the weights of nodes i, i + 1 along one axis whose n coordinates start at
    ``data[c0]``, at coordinate u (clamped outside; NaN stays NaN); ``cell`` finds the cell
    (:func:`_cell`, or :func:`_cell_even` where every axis is evenly spaced: no search loop in
    the code, so a loop over lanes compiles to straight code)."""
    if u != u:
        return 0, np.nan, np.nan
    if inv_h > 0.0 and not constant:
        return _axis_even_linear(data, c0, n, u, constant, derivative, inv_h)
    if n == 1 or constant:
        w = 0.0 if derivative else 1.0
        if n == 1 or u < data[c0]:
            return 0, w, 0.0
        if u >= data[c0 + n - 1]:
            return n - 1, w, 0.0
        return cell(data, c0, n, u, inv_h), w, 0.0
    if u < data[c0]:
        return 0, (0.0 if derivative else 1.0), 0.0
    if u > data[c0 + n - 1]:
        return n - 2, 0.0, (0.0 if derivative else 1.0)
    lo = cell(data, c0, n, u, inv_h)
    h = data[c0 + lo + 1] - data[c0 + lo]
    if derivative:
        return lo, -1.0 / h, 1.0 / h
    f = (u - data[c0 + lo]) / h
    return lo, 1.0 - f, f


@jit
def _axis_lookup(data, c0, n, u, constant, derivative, inv_h):
    """:func:`_axis_with` by :func:`_cell` (any axis)."""
    return _axis_with(_cell, data, c0, n, u, constant, derivative, inv_h)


@jit(inline=True)
def _axis_even(data, c0, n, u, constant, derivative, inv_h):
    """:func:`_axis_with` by :func:`_cell_even` (an evenly spaced or one-node axis)."""
    return _axis_with(_cell_even, data, c0, n, u, constant, derivative, inv_h)


@jit
def _slot(data, base, a, na, constant, x, y, z, t):
    """Axis slot a of a packed table: (offset of its cell in the values, the weights of its two
    nodes, the step to the second node); the step is 0 where the second weight is always 0 (an
    inert slot, a >= n_a, is (0, 1, 0, 0); a piecewise-constant or one-node axis), so every
    corner read stays inside the values and the corner sum needs no branch."""
    if a >= na:
        return 0, 1.0, 0.0, 0
    h = base + 3 + 6 * a
    code = int(data[h])
    u = x if code == 0 else (y if code == 1 else (z if code == 2 else t))
    n = int(data[h + 1])
    stride = int(data[h + 5])
    i, w0, w1 = _axis_lookup(data, base + int(data[h + 4]), n, u, constant, data[h + 2] != 0.0, data[h + 3])
    return i * stride, w0, w1, (0 if constant or n == 1 else stride)


@jit(inline=True)
def _corner_sum(data, v0, na, a0, b0, s0, a1, b1, s1, a2, b2, s2, a3, b3, s3):
    """The weighted sum over the 2**na corners of a cell whose first node is ``data[v0]``,
    slot k's nodes weighted a_k, b_k and its second node s_k values further on; corners in
    the order k0, k1, ... (slowest first) and weights multiplied in axis order, so the sum is
    bit-identical to the one over all 16 corners with inert slots (weights 1, 0; the terms of
    weight 0 add zeros)."""
    total = 0.0
    if na == 1:
        total += a0 * data[v0]
        total += b0 * data[v0 + s0]
        return total
    if na == 2:
        for k0 in range(2):
            w_0 = b0 if k0 else a0
            o_0 = v0 + k0 * s0
            total += w_0 * a1 * data[o_0]
            total += w_0 * b1 * data[o_0 + s1]
        return total
    if na == 3:
        for k0 in range(2):
            w_0 = b0 if k0 else a0
            for k1 in range(2):
                w_1 = w_0 * (b1 if k1 else a1)
                o_1 = v0 + k0 * s0 + k1 * s1
                total += w_1 * a2 * data[o_1]
                total += w_1 * b2 * data[o_1 + s2]
        return total
    for k0 in range(2):
        w_0 = b0 if k0 else a0
        for k1 in range(2):
            w_1 = w_0 * (b1 if k1 else a1)
            for k2 in range(2):
                w_2 = w_1 * (b2 if k2 else a2)
                o_2 = v0 + k0 * s0 + k1 * s1 + k2 * s2
                total += w_2 * a3 * data[o_2]
                total += w_2 * b3 * data[o_2 + s3]
    return total


@jit
def packed_at_xyzt(data, base, x, y, z, t):
    """The packed table (:func:`adrswarm.tables.pack`) at ``data[base:]``, at point (x, y, z)
    and time t: the weighted sum over the 2**n_a corners of its cell (up to four axes)."""
    na = int(data[base])
    constant = data[base + 1] != 0.0
    v0 = base + int(data[base + 2])
    o0, a0, b0, s0 = _slot(data, base, 0, na, constant, x, y, z, t)
    o1, a1, b1, s1 = _slot(data, base, 1, na, constant, x, y, z, t)
    o2, a2, b2, s2 = _slot(data, base, 2, na, constant, x, y, z, t)
    o3, a3, b3, s3 = _slot(data, base, 3, na, constant, x, y, z, t)
    return _corner_sum(data, v0 + o0 + o1 + o2 + o3, na, a0, b0, s0, a1, b1, s1, a2, b2, s2, a3, b3, s3)


@jit(inline=True)
def _header(data, base, a):
    """Axis a of the packed table at ``data[base:]``: (code, n, derivative, 1 / spacing or 0,
    absolute offset of its coordinates, stride in the values)."""
    h = base + 3 + 6 * a
    return int(data[h]), int(data[h + 1]), data[h + 2] != 0.0, data[h + 3], base + int(data[h + 4]), int(data[h + 5])


@jit(inline=True)
def _lane_slot(axis, data, live, c0, n, u, constant, derivative, inv_h, stride):
    """:func:`_slot` from a decoded header by ``axis`` (:func:`_axis_lookup` or one of its
    special cases); inert unless ``live``."""
    if not live:
        return 0, 1.0, 0.0, 0
    i, w0, w1 = axis(data, c0, n, u, constant, derivative, inv_h)
    return i * stride, w0, w1, (0 if constant or n == 1 else stride)


@jit(inline=True)
def _block_lanes(axis, data, v0, na, ns, constant, regs, n, out, slot_t, axis0, axis1, axis2):
    """The lanes of :func:`packed_block`: ``ns`` space axes (decoded headers ``axis0..2``) per
    lane, then the time slot ``slot_t`` when ``ns < na``; each space axis read by ``axis``."""
    ot, at, bt, st = slot_t
    code0, n0, d0, h0, c0, r0 = axis0
    code1, n1, d1, h1, c1, r1 = axis1
    code2, n2, d2, h2, c2, r2 = axis2
    for j in range(n):
        o0, a0, b0, s0 = _lane_slot(axis, data, ns > 0, c0, n0, regs[code0, j], constant, d0, h0, r0)
        o1, a1, b1, s1 = _lane_slot(axis, data, ns > 1, c1, n1, regs[code1, j], constant, d1, h1, r1)
        o2, a2, b2, s2 = _lane_slot(axis, data, ns > 2, c2, n2, regs[code2, j], constant, d2, h2, r2)
        o3, a3, b3, s3 = 0, 1.0, 0.0, 0
        if ns < na:
            if ns == 0:
                o0, a0, b0, s0 = ot, at, bt, st
            elif ns == 1:
                o1, a1, b1, s1 = ot, at, bt, st
            elif ns == 2:
                o2, a2, b2, s2 = ot, at, bt, st
            else:
                o3, a3, b3, s3 = ot, at, bt, st
        out[j] = _corner_sum(data, v0 + o0 + o1 + o2 + o3, na, a0, b0, s0, a1, b1, s1, a2, b2, s2, a3, b3, s3)


@jit(inline=True)
def packed_block(data, base, regs, t, n, out):
    """out[j] = :func:`packed_at_xyzt` of the packed table at ``data[base:]`` at lane j's point
    (rows 0-2 of ``regs``) and time t, for j < n, bit for bit: the header is decoded and a time
    axis looked up once for the block, the space axes (at most three) per lane, by arithmetic
    alone when they are all evenly spaced (or have one node)."""
    na = int(data[base])
    constant = data[base + 1] != 0.0
    v0 = base + int(data[base + 2])
    timed = int(data[base + 3 + 6 * (na - 1)]) == 3
    slot_t = _slot(data, base, na - 1, na, constant, 0.0, 0.0, 0.0, t)
    ns = na - 1 if timed else na
    axis0 = _header(data, base, 0)
    axis1 = _header(data, base, min(1, na - 1))
    axis2 = _header(data, base, min(2, na - 1))
    even, spaced = True, True  # every space axis evenly spaced (or one node); with more than one node
    for a in range(ns):
        one = data[base + 3 + 6 * a + 1] == 1.0
        even = even and (data[base + 3 + 6 * a + 3] > 0.0 or one)
        spaced = spaced and not one
    if even and spaced and not constant:
        _block_lanes(_axis_even_linear, data, v0, na, ns, constant, regs, n, out, slot_t, axis0, axis1, axis2)
    elif even:
        _block_lanes(_axis_even, data, v0, na, ns, constant, regs, n, out, slot_t, axis0, axis1, axis2)
    else:
        _block_lanes(_axis_lookup, data, v0, na, ns, constant, regs, n, out, slot_t, axis0, axis1, axis2)


@jit
def packed_at(data, base, q, t):
    """:func:`packed_at_xyzt` at point q float64 [d] (axes beyond d read 0)."""
    d = q.shape[0]
    return packed_at_xyzt(data, base, q[0] if d > 0 else 0.0, q[1] if d > 1 else 0.0, q[2] if d > 2 else 0.0, t)


@jit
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
            packed_block(consts, ia, regs, t, n, out)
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
