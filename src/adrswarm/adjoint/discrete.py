r"""The discrete adjoint of the flux scheme, written by hand in numba.

It runs the same discrete model as :class:`~adrswarm.adjoint.flux.FluxModel` (whose set-up it
reads: grid, steps, face velocities, control weights), forward in numba, and then its adjoint
backward through every step: for one explicit RK step with stages ``y_j = x + c_j dt k_{j-1}``,
``k_j = f(y_j)``, ``x' = x + dt sum_j b_j k_j``, given the adjoint ``l`` of ``x'``,

    kbar_j = dt b_j l + c_{j+1} dt ybar_{j+1},   ybar_j = (df/dy (y_j))^T kbar_j,   xbar = l + sum_j ybar_j,

from the last stage to the first, with ``(df/dp)^T kbar_j`` summed into the gradient. ``f`` is
the flux scheme's right-hand side: per motion and axis the MUSCL face fluxes (linear in the
face velocity and, for fixed slopes, in ``c``; the limiter's slope differentiated as
docs/optimal-control.md 2 states, the same branches as the JAX model) and mass-action
reactions at the cell centres. Its transposes are written out line by line
(:func:`axis_rate_adjoint`, :func:`reactions_adjoint`).

The tape is every step's stage states when they fit in :data:`~adrswarm.adjoint.flux.TAPE_BUDGET`
(then value and gradient cost one forward run plus the adjoint pass); else every step's start
state, the stages recomputed during the backward pass (one more forward run); else, when even
that exceeds the budget, one state per chunk of ``sqrt(n_steps)`` steps, each chunk's starts
recomputed too (two more forward runs). :meth:`DiscreteAdjoint.memory_bytes` is its size.
The JAX model is its check: ``tests/adjoint/test_discrete.py`` holds the two to 1e-10.
"""

from __future__ import annotations

import numpy as np

from adrswarm._jit import jit
from adrswarm.adjoint.controls import ControlField
from adrswarm.adjoint.flux import TAPE_BUDGET
from adrswarm.numerics import REFLECTING

__all__ = ["DiscreteAdjoint", "axis_rate", "axis_rate_adjoint", "reactions", "reactions_adjoint"]

_PERM4 = {0: (0, 1, 2, 3), 1: (0, 1, 3, 2), 2: (0, 3, 2, 1)}  # spatial axis -> line axis last
_PERM3 = {a: tuple(i - 1 for i in p[1:]) for a, p in _PERM4.items()}


@jit(inline=True)
def _slope(a, b, limiter):
    """The limited slope (0 upwind, 1 minmod, 2 van Leer; 0 where a b <= 0)."""
    if limiter == 0 or a * b <= 0.0:
        return 0.0
    if limiter == 1:
        return a if abs(a) < abs(b) else b
    return 2.0 * a * b / (a + b)


@jit
def axis_rate(x, members, u, D, h, idx, mask, limiter, wall, out):
    """Add ``-(F_{f+1} - F_f) / h`` along the last axis to ``out`` for the rows ``members``.

    x, out : float64 [ns, A, B, n] (views with the line axis last); u : [A, B, n + 1] face
    velocities; D : [ns] diffusivities; idx, mask : [n + 4] the ghost cells' sources and 0/1
    (flux._ghost_index); wall : [n + 1] 0 on a reflecting end face's diffusive flux, else 1.
    """
    _, na, nb, n = x.shape
    cell = np.empty(n + 4)
    slope = np.empty(n + 2)
    for mi in range(members.size):
        s = members[mi]
        d = D[s]
        for ia in range(na):
            for ib in range(nb):
                for g in range(n + 4):
                    cell[g] = x[s, ia, ib, idx[g]] * mask[g]
                for i in range(n + 2):
                    slope[i] = _slope(cell[i + 1] - cell[i], cell[i + 2] - cell[i + 1], limiter)
                prev = 0.0
                for f in range(n + 1):
                    vel = u[ia, ib, f]
                    if vel > 0.0:
                        F = vel * (cell[f + 1] + 0.5 * slope[f])
                    else:
                        F = vel * (cell[f + 2] - 0.5 * slope[f + 1])
                    F = F - d * (cell[f + 2] - cell[f + 1]) / h * wall[f]
                    if f > 0:
                        out[s, ia, ib, f - 1] += -(F - prev) / h
                    prev = F


@jit
def axis_rate_adjoint(x, members, u, D, h, idx, mask, limiter, wall, rbar, xbar, ubar, Dbar):
    """The transpose of :func:`axis_rate` at ``x``: given ``rbar`` [ns, A, B, n] (the adjoint of
    the rate), add ``(d rate / d x)^T rbar`` to ``xbar`` [ns, A, B, n], ``(d rate / d u)^T rbar``
    to ``ubar`` [A, B, n + 1] and ``(d rate / d D)^T rbar`` to ``Dbar`` [ns]."""
    _, na, nb, n = x.shape
    cell = np.empty(n + 4)
    slope = np.empty(n + 2)
    dsa = np.empty(n + 2)
    dsb = np.empty(n + 2)
    cbar = np.empty(n + 4)
    sbar = np.empty(n + 2)
    inv_h = 1.0 / h
    for mi in range(members.size):
        s = members[mi]
        d = D[s]
        dbar = 0.0
        for ia in range(na):
            for ib in range(nb):
                for g in range(n + 4):
                    cell[g] = x[s, ia, ib, idx[g]] * mask[g]
                    cbar[g] = 0.0
                for i in range(n + 2):
                    a = cell[i + 1] - cell[i]
                    b = cell[i + 2] - cell[i + 1]
                    sbar[i] = 0.0
                    slope[i], dsa[i], dsb[i] = 0.0, 0.0, 0.0
                    if limiter != 0 and a * b > 0.0:
                        if limiter == 1:
                            if abs(a) < abs(b):
                                slope[i], dsa[i] = a, 1.0
                            else:
                                slope[i], dsb[i] = b, 1.0
                        else:
                            den = a + b
                            ra, rb = a / den, b / den
                            slope[i] = 2.0 * a * b / den
                            dsa[i] = 2.0 * rb * rb
                            dsb[i] = 2.0 * ra * ra
                for f in range(n + 1):
                    Fbar = 0.0
                    if f < n:
                        Fbar += rbar[s, ia, ib, f]
                    if f > 0:
                        Fbar -= rbar[s, ia, ib, f - 1]
                    Fbar *= inv_h
                    if Fbar == 0.0:
                        continue
                    vel = u[ia, ib, f]
                    if vel > 0.0:
                        ubar[ia, ib, f] += (cell[f + 1] + 0.5 * slope[f]) * Fbar
                        lb = vel * Fbar
                        cbar[f + 1] += lb
                        sbar[f] += 0.5 * lb
                    else:
                        ubar[ia, ib, f] += (cell[f + 2] - 0.5 * slope[f + 1]) * Fbar
                        rb_ = vel * Fbar
                        cbar[f + 2] += rb_
                        sbar[f + 1] -= 0.5 * rb_
                    coef = d * wall[f] * inv_h * Fbar
                    cbar[f + 2] -= coef
                    cbar[f + 1] += coef
                    dbar -= wall[f] * (cell[f + 2] - cell[f + 1]) * inv_h * Fbar
                for i in range(n + 2):
                    if sbar[i] != 0.0:
                        ab = dsa[i] * sbar[i]
                        bb = dsb[i] * sbar[i]
                        cbar[i + 1] += ab - bb
                        cbar[i] -= ab
                        cbar[i + 2] += bb
                for g in range(n + 4):
                    if mask[g] != 0.0:
                        xbar[s, ia, ib, idx[g]] += cbar[g]
        Dbar[s] += dbar


@jit
def reactions(x, k, reactants, ptr, ent_s, ent_v, out):
    """Add the mass-action rates to ``out``: x, out [ns, n_cells]; k [n_r, n_cells]; reaction
    r's net stoichiometry is entries ``ptr[r]:ptr[r + 1]`` of (ent_s, ent_v)."""
    nr, nc = k.shape
    for r in range(nr):  # reaction-major: each cell still adds the reactions in order
        a = reactants[r, 0]
        b = reactants[r, 1]
        for e in range(ptr[r], ptr[r + 1]):
            s = ent_s[e]
            v = ent_v[e]
            if b >= 0:
                for c in range(nc):
                    out[s, c] += v * (k[r, c] * x[a, c] * x[b, c])
            else:
                for c in range(nc):
                    out[s, c] += v * (k[r, c] * x[a, c])


@jit
def reactions_adjoint(x, k, reactants, ptr, ent_s, ent_v, obar, xbar, kbar):
    """The transpose of :func:`reactions` at ``x``: given ``obar`` [ns, n_cells], add to ``xbar``
    [ns, n_cells] and ``kbar`` [n_r, n_cells]."""
    nr, nc = k.shape
    rbar = np.empty(nc)
    for r in range(nr):
        a = reactants[r, 0]
        b = reactants[r, 1]
        rbar[:] = 0.0
        for e in range(ptr[r], ptr[r + 1]):
            s = ent_s[e]
            v = ent_v[e]
            for c in range(nc):
                rbar[c] += v * obar[s, c]
        if b >= 0:
            for c in range(nc):
                kbar[r, c] += rbar[c] * x[a, c] * x[b, c]
                xbar[a, c] += rbar[c] * k[r, c] * x[b, c]
                xbar[b, c] += rbar[c] * k[r, c] * x[a, c]
        else:
            for c in range(nc):
                kbar[r, c] += rbar[c] * x[a, c]
                xbar[a, c] += rbar[c] * k[r, c]


class DiscreteAdjoint:
    """Forward run and discrete adjoint of a :class:`~adrswarm.adjoint.flux.FluxModel`'s scheme.

    ``run(p, fields_at, tape)`` gives the masses [n_out, ns] (and fields at the outputs
    ``fields_at``) and, with ``tape``, what :meth:`gradient` needs; ``gradient(tape, mbar,
    fbar)`` gives ``d J / d p`` [controls.size] from ``mbar = dJ/d masses`` and ``fbar = dJ/d
    fields``. ``stages``: keep every stage on the tape (default: when it fits in TAPE_BUDGET).
    """

    def __init__(self, model, stages: bool | None = None):
        self.model = m = model
        self.controls = m.controls.items
        self.slices = m.controls.slices()
        self.ns = m.x0.shape[0]
        self.S = len(m.rk_c)
        self.n_steps = m.n_steps
        self.rk_c, self.rk_b = [float(c) for c in m.rk_c], [float(b) for b in m.rk_b]
        self.limiter = int(m.solver.limiter)
        n_cells = int(np.prod(m.shape))
        state = 8 * self.ns * n_cells
        self.keep_stages = state * self.n_steps * self.S <= TAPE_BUDGET if stages is None else bool(stages)
        # without stages: every step's start, or (above the budget too) one state per chunk of
        # sqrt(n_steps) steps, the chunk's starts recomputed in the backward pass
        whole = state * self.n_steps <= TAPE_BUDGET
        self.chunk = 1 if whole else max(1, int(round(np.sqrt(self.n_steps))))
        self.mass_rows = m._mass_rows()
        self.walls = {}  # per axis [n + 1]: 0 on a reflecting end face's diffusive flux, else 1
        for a in range(m.dim):
            w = np.ones(m.shape[2 - a] + 1)
            if m.solver.mode[a] == REFLECTING:
                w[0] = w[-1] = 0.0
            self.walls[a] = w
        self.ghosts = {a: (np.ascontiguousarray(i), np.ascontiguousarray(k)) for a, (i, k) in m.ghosts.items()}
        # stage times' control weights, flattened over (step, stage)
        self.tw = {i: w.reshape(-1, w.shape[-1]) for i, w in m.time_weights.items()}
        # reactions
        nr = len(m.k_fixed)
        self.reactants = np.ascontiguousarray(m.reactants, dtype=np.int64).reshape(nr, 2)
        ptr, es, ev = [0], [], []
        for r in range(nr):
            nz = np.flatnonzero(m.stoich[r])
            es += [int(s) for s in nz]
            ev += [float(m.stoich[r, s]) for s in nz]
            ptr.append(len(es))
        self.ptr = np.array(ptr, dtype=np.int64)
        self.ent_s = np.array(es, dtype=np.int64)
        self.ent_v = np.array(ev, dtype=np.float64)
        self.k_base = np.empty((nr, n_cells))
        for r, k in enumerate(m.k_fixed):
            self.k_base[r] = k if isinstance(k, float) else np.asarray(k).ravel()
        self.k_groups = {}  # control index -> reactions it sets
        for r, ci in m.k_controls.items():
            self.k_groups.setdefault(ci, []).append(r)
        self.W_k = {i: w.reshape(n_cells, -1) for i, w in m.k_weights.items()}

    def memory_bytes(self) -> int:
        """The tape of one value-and-gradient evaluation [bytes] (see the module docstring)."""
        state = 8 * self.ns * int(np.prod(self.model.shape))
        if self.keep_stages:
            return state * self.n_steps * self.S
        n_kept = -(-self.n_steps // self.chunk)
        return state * (n_kept + self.chunk + self.S)

    # ---- the parameters of one control vector
    def _params(self, p):
        m = self.model
        p = np.asarray(p, dtype=np.float64)
        mats, consts = {}, {}
        for i, (c, s) in enumerate(zip(self.controls, self.slices)):
            if isinstance(c, ControlField):
                mats[i] = c.matrix(p[s])
            else:
                consts[i] = float(p[s][0])
        D = m.D.copy()
        for i, members, d_inh in m.D_controls:
            D[members] = d_inh + consts[i]
        # per (motion, axis): a callable giving the face velocities of stage q = step * S + j
        u = {}
        for mo, (_, axes) in enumerate(m.transport):
            for a, fixed, per, ci, W in axes:
                if fixed is not None:
                    u[(mo, a)] = ("fixed", np.ascontiguousarray(fixed))
                elif per is not None:
                    u[(mo, a)] = ("per", per.reshape((-1,) + per.shape[2:]))
                else:
                    face_shape = W.shape[:-1]
                    W2 = W.reshape(-1, W.shape[-1])
                    U = (self.tw[ci] @ mats[ci].T) @ W2.T  # [steps * S, n_faces]
                    u[(mo, a)] = ("ctrl", U.reshape((-1,) + face_shape), W2, ci)
        # k per stage: the fixed rows and, per controlled field, [steps * S, n_cells]
        k = self.k_base.copy()
        k_stage = {}
        for ci, rs in self.k_groups.items():
            if ci in self.W_k:
                k_stage[ci] = (self.tw[ci] @ mats[ci].T) @ self.W_k[ci].T
            else:
                k[rs] = consts[ci]
        return D, u, k, k_stage

    def _u(self, spec, q):
        return spec[1] if spec[0] == "fixed" else spec[1][q]

    def _k(self, k, k_stage, q):
        if not k_stage:
            return k
        k = k.copy()
        for ci, K in k_stage.items():
            k[self.k_groups[ci]] = K[q]
        return k

    def _rhs(self, x, q, params, out):
        D, u, k, k_stage = params
        m = self.model
        out[:] = 0.0
        for mo, (members, axes) in enumerate(m.transport):
            for a, *_ in axes:
                idx, mask = self.ghosts[a]
                axis_rate(
                    x.transpose(_PERM4[a]),
                    members,
                    self._u(u[(mo, a)], q).transpose(_PERM3[a]),
                    D,
                    float(m.h[a]),
                    idx,
                    mask,
                    self.limiter,
                    self.walls[a],
                    out.transpose(_PERM4[a]),
                )
        if self.ptr[-1]:
            ns = self.ns
            reactions(
                x.reshape(ns, -1),
                self._k(k, k_stage, q),
                self.reactants,
                self.ptr,
                self.ent_s,
                self.ent_v,
                out.reshape(ns, -1),
            )

    def _step(self, x, n, params, stages=None):
        """x after step n (a new array); ``stages`` [S, ...] receives the stage states."""
        dt = float(self.model.steps.dt[n])
        acc = np.zeros_like(x)
        kk = np.empty_like(x)
        stage = x
        for j, (c, b) in enumerate(zip(self.rk_c, self.rk_b)):
            stage = x if c == 0.0 else x + (c * dt) * kk
            if stages is not None:
                stages[j] = stage
            self._rhs(stage, n * self.S + j, params, kk)
            acc += b * kk
        return x + dt * acc

    # ---- forward
    def run(self, p, fields_at=(), tape: bool = False):
        """(masses [n_out, ns], fields [len(fields_at), ns, NZ, NY, NX] or None, tape or None)."""
        m = self.model
        params = self._params(p)
        x = np.ascontiguousarray(m.x0, dtype=np.float64)
        n_out = len(m.times)
        masses = np.empty((n_out, self.ns))
        want = {int(s): i for i, s in enumerate(fields_at)}
        fields = np.empty((len(fields_at),) + x.shape) if fields_at else None
        by_row = {}
        for s, row in enumerate(self.mass_rows):
            by_row.setdefault(int(row), []).append(s)

        def record(row, x):
            for s in by_row.get(row, ()):
                masses[s] = x.sum(axis=(1, 2, 3)) * m.volume
                if s in want:
                    fields[want[s]] = x

        record(0, x)
        starts = stage_tape = None
        if tape:
            if self.keep_stages:
                stage_tape = np.empty((self.n_steps, self.S) + x.shape)
            else:
                starts = {}
        for n in range(self.n_steps):
            if starts is not None and n % self.chunk == 0:
                starts[n] = x
            x = self._step(x, n, params, None if stage_tape is None else stage_tape[n])
            record(n + 1, x)
        out_tape = (params, starts, stage_tape) if tape else None
        return masses, fields, out_tape

    # ---- backward
    def gradient(self, tape, mbar, fbar=None, fields_at=()) -> np.ndarray:
        """``d J / d p`` [controls.size] from the adjoints of the outputs: ``mbar`` [n_out, ns]
        (d J / d masses) and ``fbar`` [len(fields_at), ns, NZ, NY, NX] (d J / d fields)."""
        m = self.model
        params, starts, stage_tape = tape
        D, u, k, k_stage = params
        shape = m.x0.shape
        ns = self.ns
        seeds = {}  # row of [x0, x1, ...] -> adjoint seed
        for s, row in enumerate(self.mass_rows):
            add = np.broadcast_to(np.asarray(mbar[s], dtype=np.float64)[:, None, None, None] * m.volume, shape)
            seeds[int(row)] = seeds.get(int(row), 0.0) + add
        for i, s in enumerate(fields_at):
            if fbar is not None:
                row = int(self.mass_rows[int(s)])
                seeds[row] = seeds.get(row, 0.0) + fbar[i]
        lam = np.zeros(shape) + seeds.get(self.n_steps, 0.0)
        ubar = {key: np.zeros(spec[1].shape) for key, spec in u.items() if spec[0] == "ctrl"}
        Dbar = np.zeros(ns)
        kbar_const = {ci: 0.0 for ci in self.k_groups if ci not in self.W_k}
        kbar_stage = {ci: np.zeros(K.shape) for ci, K in k_stage.items()}
        kbar = np.zeros_like(k)
        kbar_acc = np.zeros_like(k)
        stages = np.empty((self.S,) + shape)
        ybar = np.empty(shape)
        chunk_starts = {}
        scratch = {}  # the unused velocity adjoints of fixed face velocities
        for n in range(self.n_steps - 1, -1, -1):
            if stage_tape is not None:
                ys = stage_tape[n]
            else:
                if n not in chunk_starts:  # recompute the starts of the chunk holding step n
                    first = n - n % self.chunk
                    chunk_starts = {first: starts[first]}
                    for i in range(first, n):
                        chunk_starts[i + 1] = self._step(chunk_starts[i], i, params)
                self._step(chunk_starts[n], n, params, stages)
                ys = stages
            dt = float(m.steps.dt[n])
            xbar = lam.copy()
            ynext = None
            for j in range(self.S - 1, -1, -1):
                kb = (dt * self.rk_b[j]) * lam
                if ynext is not None and self.rk_c[j + 1] != 0.0:
                    kb += (self.rk_c[j + 1] * dt) * ynext
                q = n * self.S + j
                ybar = np.zeros(shape)
                y = ys[j]
                for mo, (members, axes) in enumerate(m.transport):
                    for a, *_ in axes:
                        idx, mask = self.ghosts[a]
                        spec = u[(mo, a)]
                        uq = self._u(spec, q)
                        ub = ubar[(mo, a)][q] if spec[0] == "ctrl" else scratch.setdefault((mo, a), np.zeros(uq.shape))
                        axis_rate_adjoint(
                            y.transpose(_PERM4[a]),
                            members,
                            uq.transpose(_PERM3[a]),
                            D,
                            float(m.h[a]),
                            idx,
                            mask,
                            self.limiter,
                            self.walls[a],
                            kb.transpose(_PERM4[a]),
                            ybar.transpose(_PERM4[a]),
                            ub.transpose(_PERM3[a]),
                            Dbar,
                        )
                if self.ptr[-1]:
                    kbar[:] = 0.0
                    reactions_adjoint(
                        y.reshape(ns, -1),
                        self._k(k, k_stage, q),
                        self.reactants,
                        self.ptr,
                        self.ent_s,
                        self.ent_v,
                        kb.reshape(ns, -1),
                        ybar.reshape(ns, -1),
                        kbar,
                    )
                    for ci, K in kbar_stage.items():
                        K[q] = kbar[self.k_groups[ci]].sum(axis=0)
                    if kbar_const:
                        kbar_acc += kbar
                xbar += ybar
                ynext = ybar
            lam = xbar
            if n in seeds:
                lam = lam + seeds[n]
        # d J / d p from the adjoints of the velocities, k and D
        mats_bar = {
            i: np.zeros((c.n_space, c.n_time)) for i, c in enumerate(self.controls) if isinstance(c, ControlField)
        }
        consts_bar = {i: 0.0 for i, c in enumerate(self.controls) if not isinstance(c, ControlField)}
        for key, spec in u.items():
            if spec[0] == "ctrl":
                _, U, W2, ci = spec
                Ub = ubar[key].reshape(U.shape[0], -1)
                mats_bar[ci] += (Ub @ W2).T @ self.tw[ci]
        for ci, K in kbar_stage.items():
            mats_bar[ci] += (K @ self.W_k[ci]).T @ self.tw[ci]
        for ci in kbar_const:
            consts_bar[ci] += float(kbar_acc[self.k_groups[ci]].sum())
        for i, members, _ in m.D_controls:
            consts_bar[i] += float(Dbar[members].sum())
        g = np.zeros(m.controls.size)
        for i, (c, s) in enumerate(zip(self.controls, self.slices)):
            g[s] = c.from_matrix(mats_bar[i]).ravel() if i in mats_bar else consts_bar[i]
        return g
