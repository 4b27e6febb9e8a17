r"""The differentiable macro model: the fixed-grid flux scheme of :mod:`adrswarm.macro.fv.flux`
written in JAX, differentiated by reverse-mode automatic differentiation.

It is the same discrete model as ``method="fv", advection="flux", diffusion="coupled"`` step for
step: the same fine grid and initial fields (set up by :class:`~adrswarm.macro.fv.flux.FluxSolver`
itself), MUSCL states with the same limiter, upwinded face fluxes with the face velocity at the
face centre, central diffusion, mass-action reactions at the cell centres, the same explicit RK
stages and the same steps (:func:`~adrswarm.numerics.steps_to_cover` per output interval).
``tests/adjoint/test_flux_mirror.py`` holds the two to 1e-8 relative on every shipped example.
Why this scheme and not the co-moving default: docs/optimal-control.md 2.

Controls (:mod:`adrswarm.adjoint.controls`) replace a velocity component, a rate constant or a
motion's ``D_act``; every one enters linearly through precomputed weights (a face's or a cell
centre's weights over the control values, and each stage time's weights over the control's
time intervals), so the model is smooth in them except where the scheme itself is not
(docs/optimal-control.md 2: the sign of a face velocity, the limiter's switches).

Memory: the steps run as a scan over chunks of ``chunk`` steps, each chunk under
:func:`jax.checkpoint`, so the reverse pass stores one state per chunk and recomputes a chunk's
states while it goes back through it: about ``(n_steps / chunk + chunk (stages + 2))`` states
instead of ``n_steps (stages + 2)`` (:func:`memory_estimate`, included in
:func:`adrswarm.resources.gradient_estimate`; a run above the machine's memory is refused
before work unless ``allow_large``). Chunks are used only when the whole tape exceeds
:data:`TAPE_BUDGET`, since they cost one more forward pass.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from adrswarm.adjoint.controls import ControlField, Controls
from adrswarm.numerics import OPEN, PERIODIC, REFLECTING, TABLEAUX, loss_rates, steps_to_cover
from adrswarm.probe import max_speed_per_axis
from adrswarm.scenario import ScenarioError
from adrswarm.scenario.rules import varying_diffusion_problems

__all__ = ["FluxModel", "memory_estimate", "jax_module"]

_PERM_AXIS = {0: 3, 1: 2, 2: 1}  # spatial axis -> array axis of [s, z, y, x]


def jax_module():
    """``(jax, jax.numpy)`` with float64 enabled; a clear error when JAX is not installed."""
    try:
        import jax
    except ImportError:  # pragma: no cover - depends on the environment
        raise ImportError(
            "gradients of the macro model need JAX: pip install 'adrswarm[design]' (or pip install jax)"
        ) from None
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    return jax, jnp


def _ghost_index(n: int, mode: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices and 0/1 mask of cells -2 .. n + 1 of a line of ``n`` (flux_last_axis's ghosts)."""
    idx, mask = np.zeros(n + 4, dtype=np.int64), np.ones(n + 4)
    for i in range(-2, n + 2):
        if 0 <= i < n:
            j = i
        elif mode == OPEN:
            j, mask[i + 2] = 0, 0.0
        elif mode == PERIODIC:
            j = i % n
        else:
            period = 2 * n
            j = i % period
            j = j if j < n else period - 1 - j
        idx[i + 2] = j
    return idx, mask


_VAN_LEER = []


def _van_leer():
    """van Leer's slope ``2 a b / (a + b)`` (for a b > 0) with its derivatives written as
    ``2 (b / (a + b))^2`` and ``2 (a / (a + b))^2``: bounded by 2, where the derivative JAX
    would form, ``2 b^2 / (a + b)^2``, underflows to 0/0 in the far tails of a swarm."""
    if not _VAN_LEER:
        jax, _ = jax_module()

        @jax.custom_jvp
        def slope(a, b):
            return 2.0 * a * b / (a + b)

        @slope.defjvp
        def _(primals, tangents):
            a, b = primals
            da, db = tangents
            den = a + b
            ra, rb = a / den, b / den
            return 2.0 * a * b / den, 2.0 * (rb * rb * da + ra * ra * db)

        _VAN_LEER.append(slope)
    return _VAN_LEER[0]


def _sum(terms):
    out = terms[0]
    for t in terms[1:]:
        out = out + t
    return out


def _fix_faces(u: np.ndarray, ax: int, mode: int) -> np.ndarray:
    """FluxSolver's face rules on an array whose axis ``ax`` runs over faces (a trailing axis of
    weights allowed): no flow through a reflecting wall, one face for both periodic ends."""
    u = np.array(u, dtype=np.float64, copy=True)
    idx_lo = [slice(None)] * u.ndim
    idx_hi = [slice(None)] * u.ndim
    idx_lo[ax], idx_hi[ax] = 0, -1
    if mode == REFLECTING:
        u[tuple(idx_lo)] = 0.0
        u[tuple(idx_hi)] = 0.0
    elif mode == PERIODIC:
        u[tuple(idx_hi)] = u[tuple(idx_lo)]
    return u


@dataclasses.dataclass(frozen=True)
class _Steps:
    """Every step of a run: start time, length, the output slot reached after it (-1: none)."""

    t: np.ndarray  # [n]
    dt: np.ndarray  # [n]
    slot: np.ndarray  # int64 [n]
    n_outputs_at_start: int  # outputs at t = 0 (before any step)


def _schedule(times: np.ndarray, dt_max: float) -> _Steps:
    """The steps FluxSolver.step_to takes to reach each output time in turn."""
    t_now, ts, dts, slots = 0.0, [], [], []
    at_start = 0
    for slot, t in enumerate(times):
        remaining = t - t_now
        if remaining <= 1e-12 * max(1.0, abs(t)):
            if not ts:
                at_start += 1
            else:
                slots[-1] = slots[-1] if slots[-1] >= 0 else slot
            continue
        n = max(1, steps_to_cover(remaining, dt_max))
        dt = remaining / n
        for _ in range(n):
            ts.append(t_now)
            dts.append(dt)
            slots.append(-1)
            t_now += dt
        slots[-1] = slot
        t_now = float(t)
    return _Steps(np.array(ts), np.array(dts), np.array(slots, dtype=np.int64), at_start)


#: Largest reverse-pass tape kept whole [bytes]; above it the steps are checkpointed in chunks.
TAPE_BUDGET = 512 * 2**20


def _best_chunk(n_steps: int, stages: int) -> int:
    """The chunk that minimises :func:`memory_estimate`: ``sqrt(n_steps / per_step)``."""
    return max(1, round(math.sqrt(max(n_steps, 1) / (4 * (stages + 2)))))


def memory_estimate(
    n_cells: int, n_species: int, n_steps: int, stages: int, chunk: int | None = None, whole: bool = False
) -> int:
    """Bytes the reverse pass keeps [bytes]: with checkpointed chunks one state per chunk plus one
    chunk's stage values; ``whole``: every step's stage values. A factor 4 covers the
    intermediate arrays of a stage (MUSCL states, fluxes) that XLA keeps."""
    chunk = chunk or _best_chunk(n_steps, stages)
    state = 8 * n_cells * n_species
    per_step = 4 * (stages + 2)
    if whole:
        return int(state * n_steps * per_step)
    return int(state * (math.ceil(n_steps / chunk) + chunk * per_step))


class FluxModel:
    """The JAX flux scheme for ``scenario`` with ``controls`` replacing parts of it.

    fv : overrides of ``options.macro.fv`` (``refine``, ``limiter``, ``reaction_integrator``,
    ``courant``, ``dt``); the scheme is always ``advection="flux", diffusion="coupled"``.
    chunk : steps per checkpointed chunk (default ``sqrt(n_steps)``).

    The step is fixed for every control vector within the bounds (:attr:`dt_max`), so the
    discrete model does not jump when a control moves; run the numba flux scheme with
    ``fv={"dt": model.dt_max}`` to get the same steps.
    """

    def __init__(
        self,
        scenario,
        controls: Controls | None = None,
        *,
        fv: dict | None = None,
        chunk=None,
        checkpoint: bool | None = None,
        allow_large: bool = False,
    ):
        from adrswarm.macro.fv.flux import FluxSolver
        from adrswarm.macro.fv.plan import plan

        self.controls = controls if controls is not None else Controls()
        fv = dict(fv or {})
        fv.update(advection="flux", diffusion="coupled")
        sc = scenario.with_options("macro", method="fv", fv=fv)
        self.scenario = sc
        opts = sc.options.macro
        self.fv = opts.fv
        problems = self._control_problems(sc)
        if problems:
            raise ScenarioError(problems)
        p = plan(sc, opts)
        dt_max = min(p.dt_max, self._control_step_limit(sc, p))
        self.dt_max = float(dt_max)
        self.plan = dataclasses.replace(p, dt_max=self.dt_max)
        solver = FluxSolver(sc, self.fv, self.plan)
        self.solver = solver
        self.dim = sc.dim
        self.h = solver.h
        self.volume = solver.volume
        self.x0 = solver.x.copy()
        self.species = sc.species_names
        self.times = sc.output_times()
        self.steps = _schedule(self.times, self.dt_max)
        self.rk_c, self.rk_b = solver.rk_c, solver.rk_b
        self.shape = self.x0.shape[1:]
        n = int(len(self.steps.t))
        self.chunk = int(chunk or _best_chunk(n, len(self.rk_c)))
        # Checkpoint chunks only when the whole tape would not fit (it costs one more forward pass).
        tape = memory_estimate(int(np.prod(self.shape)), self.x0.shape[0], n, len(self.rk_c), chunk=n, whole=True)
        self.checkpoint = tape > TAPE_BUDGET if checkpoint is None else bool(checkpoint)
        if not allow_large:
            from adrswarm import resources

            found = resources.problems(self.resource_estimate())
            if found:
                raise resources.ResourceError(found)
        self._setup_transport(sc, solver)
        self._setup_reactions(sc, solver)
        self._compiled = {}

    # ---- set-up
    def _control_problems(self, sc) -> list[str]:
        problems = []
        if sc.free_cells is not None:  # the JAX scheme has no closed cells: it would be silently wrong
            problems.append("gradients do not support obstacles, an outline or a map yet; remove them to design")
        motions = sc.motions
        for c in self.controls.items:
            kind = c.target[0]
            if kind == "velocity":
                _, motion, axis = c.target
                if motion not in motions:
                    problems.append(f"control {c.label}: no motion {motion!r} (motions: {', '.join(motions)})")
                elif not 0 <= int(axis) < sc.dim:
                    problems.append(f"control {c.label}: axis must lie in [0, {sc.dim - 1}], got {axis}")
                if any(AX not in ("x", "y", "z", "t")[: sc.dim] + ("t",) for AX in c.axes):
                    problems.append(f"control {c.label}: axes {c.axes} are not axes of this {sc.dim}-D scenario")
            elif kind in ("rate", "k"):
                reactions = c.target[1]
                bad = [r for r in reactions if not 0 <= int(r) < len(sc.reactions)]
                if bad or not reactions:
                    problems.append(
                        f"control {c.label}: reactions must be indices in [0, {len(sc.reactions) - 1}], got {reactions}"
                    )
            elif kind == "D_act" and c.target[1] not in motions:
                problems.append(f"control {c.label}: no motion {c.target[1]!r} (motions: {', '.join(motions)})")
            lo, hi = c.bounds()
            if kind in ("rate", "k", "D_act") and np.any(lo < 0):
                problems.append(f"control {c.label}: a rate constant or D_act needs a lower bound >= 0, got {lo.min()}")
            if np.any(~np.isfinite(lo)) or np.any(~np.isfinite(hi)) or np.any(hi < lo):
                problems.append(f"control {c.label}: give finite bounds with lower <= upper")
            elif np.any(c.values.ravel() < lo) or np.any(c.values.ravel() > hi):
                problems.append(f"control {c.label}: its values must lie within its bounds [{lo.min()}, {hi.max()}]")
        problems += varying_diffusion_problems(sc, "the gradient model takes one D per motion (a number or a control)")
        for r, rs in enumerate(sc.reactions):
            if isinstance(rs.k, str) and "t" in sc.network.k_expr[r].variables() and not self._k_controlled(r):
                problems.append(
                    f"reactions[{r}].k = {rs.k!r} depends on time: the gradient model takes rate constants "
                    "constant in time or given as controls"
                )
        return problems

    def _k_controlled(self, r: int) -> bool:
        return any(c.target[0] in ("rate", "k") and r in c.target[1] for c in self.controls.items)

    def _velocity_control(self, motion: str, axis: int):
        found = [
            c
            for c in self.controls.items
            if c.target[0] == "velocity" and c.target[1] == motion and int(c.target[2]) == axis
        ]
        return found[-1] if found else None

    def _control_step_limit(self, sc, p) -> float:
        """The flux scheme's step limit with every control at its bound (speeds, D)."""
        fv = self.fv
        speeds = np.zeros(sc.dim)
        D = sc.diffusion().copy()
        for name, motion in sc.motions.items():
            own = max_speed_per_axis(sc, [motion.field])
            for a in range(sc.dim):
                c = self._velocity_control(name, a)
                if c is not None:
                    lo, hi = c.bounds()
                    own[a] = max(abs(lo).max(), abs(hi).max())
            speeds = np.maximum(speeds, own)
        for c in self.controls.items:
            if c.target[0] == "D_act":
                members = [i for i, s in enumerate(sc.species) if s.motion == c.target[1]]
                D[members] = np.maximum(D[members], sc.motions[c.target[1]].D_inh + c.bounds()[1][0])
        courant = fv.courant if fv.courant is not None else 0.4
        limits = [courant * p.cell_size[a] / speeds[a] for a in range(sc.dim) if speeds[a] > 0]
        rate = 2.0 * sum(speeds[a] / p.cell_size[a] for a in range(sc.dim))
        rate += 4.0 * float(D.max(initial=0.0)) * sum(1.0 / ha**2 for ha in p.cell_size)
        if rate > 0:
            limits.append(0.9 * TABLEAUX[fv.reaction_integrator].beta / rate)
        k = sc.network.k.copy()
        for c in self.controls.items:
            if c.target[0] in ("rate", "k"):
                k[list(c.target[1])] = np.maximum(k[list(c.target[1])], c.bounds()[1].max())
        x0 = sc.initial_concentration()
        top = x0.reshape(len(x0), -1).max(axis=1)
        lam = float(loss_rates(dataclasses.replace(sc.network, k=k), top).max(initial=0.0))
        if lam > 0:
            limits.append(TABLEAUX[fv.reaction_integrator].beta / lam)
        return min(limits) if limits else p.dt_max

    def _stage_times(self) -> np.ndarray:
        """[n_steps, stages] the time of every RK stage (FluxSolver: t + c dt)."""
        return self.steps.t[:, None] + self.rk_c[None, :] * self.steps.dt[:, None]

    def _setup_transport(self, sc, solver) -> None:
        """Per motion and axis: the face velocities that do not depend on the controls (fixed, or
        per stage when the field depends on time) and the weights of a controlled component."""
        self.transport = []  # (members, [(axis, fixed u | None, per-stage u | None, control index, W)])
        stage_t = self._stage_times()
        control_index = {id(c): i for i, c in enumerate(self.controls.items)}
        names = list(sc.motions)
        for members, field, faces, cached in solver.motions:
            motion = sc.species[int(members[0])].motion
            assert motion in names
            axes = []
            for a in range(self.dim):
                ax = 2 - a  # array axis of [z, y, x]
                pts, face_shape = faces[a]
                c = self._velocity_control(motion, a)
                if c is not None:
                    W = c.space_weights(pts).reshape(face_shape + (c.n_space,))
                    W = _fix_faces(W, ax, solver.mode[a])
                    axes.append((a, None, None, control_index[id(c)], W))
                    continue
                if not field.is_time_dependent:
                    axes.append((a, cached[a], None, None, None))
                    continue
                per = np.empty(stage_t.shape + face_shape)
                for i in range(stage_t.shape[0]):
                    for j in range(stage_t.shape[1]):
                        u = field(pts, float(stage_t[i, j]))[:, a].reshape(face_shape)
                        per[i, j] = _fix_faces(u, ax, solver.mode[a])
                axes.append((a, None, per, None, None))
            self.transport.append((np.asarray(members), axes))
        # D per species, and which entries a D_act control sets
        self.D = solver.D.copy()
        self.D_controls = []
        for i, c in enumerate(self.controls.items):
            if c.target[0] == "D_act":
                members = [s for s, sp in enumerate(sc.species) if sp.motion == c.target[1]]
                self.D_controls.append((i, np.array(members), sc.motions[c.target[1]].D_inh))
        self.time_weights = {
            i: c.time_weights(stage_t.ravel()).reshape(stage_t.shape + (c.n_time,))
            for i, c in enumerate(self.controls.items)
            if isinstance(c, ControlField)
        }
        self.ghosts = {}
        for a in range(self.dim):
            n = self.shape[2 - a]
            self.ghosts[a] = _ghost_index(n, solver.mode[a])

    def _setup_reactions(self, sc, solver) -> None:
        net = sc.network
        self.reactants = net.reactants.astype(np.int64)
        self.stoich = net.stoich
        d = self.dim
        centres = []
        for a in range(d):
            n = self.shape[2 - a]
            centres.append(solver.lower[a] + self.h[a] * 0.5 + self.h[a] * np.arange(n))
        mesh = np.meshgrid(*centres[::-1], indexing="ij")  # reverse axis order: [.., y, x]
        pts = np.stack([m.ravel() for m in mesh[::-1]], axis=1)
        self.cell_points = pts
        self.k_fixed = []  # per reaction: float, or a field [NZ, NY, NX]
        for r in range(net.n_reactions):
            expr = net.k_expr[r] if net.k_expr else None
            if expr is None:
                self.k_fixed.append(float(net.k[r]))
            else:
                self.k_fixed.append(np.asarray(expr(pts, 0.0), dtype=np.float64).reshape(self.shape))
        self.k_controls = {}  # reaction -> control index (the last control naming it wins)
        self.k_weights = {}
        for i, c in enumerate(self.controls.items):
            if c.target[0] in ("rate", "k"):
                for r in c.target[1]:
                    self.k_controls[int(r)] = i
                if isinstance(c, ControlField):
                    self.k_weights[i] = c.space_weights(pts).reshape(self.shape + (c.n_space,))

    # ---- the discrete model in JAX
    def _functions(self, fields_at: tuple[int, ...]):
        """(run(p) -> masses [n_out, ns] and fields [len(fields_at), ns, NZ, NY, NX])."""
        jax, jnp = jax_module()
        from jax import lax

        controls = self.controls.items
        slices = self.controls.slices()
        limiter = self.solver.limiter
        modes = self.solver.mode
        h = self.h
        rk_c, rk_b = [float(c) for c in self.rk_c], [float(b) for b in self.rk_b]
        n_steps = len(self.steps.t)
        chunk = self.chunk
        n_chunks = max(1, math.ceil(n_steps / chunk))
        pad = n_chunks * chunk - n_steps
        volume = self.volume

        def padded(a, fill=0):
            a = np.asarray(a)
            extra = np.full((pad,) + a.shape[1:], fill, dtype=a.dtype)
            out = np.concatenate([a, extra], axis=0) if pad else a
            return out.reshape((n_chunks, chunk) + a.shape[1:])

        # Per-step inputs: dt, the stage times' control weights, per-stage face velocities.
        slot_of = {s: i for i, s in enumerate(fields_at)}
        field_slot = np.array([slot_of.get(int(s), -1) for s in self.steps.slot], dtype=np.int64)
        xs = {"dt": padded(self.steps.dt), "fslot": padded(field_slot, -1)}
        for i, w in self.time_weights.items():
            xs[f"tw{i}"] = padded(w)
        for m, (_, axes) in enumerate(self.transport):
            for a, _, per, _, _ in axes:
                if per is not None:
                    xs[f"u{m}_{a}"] = padded(per)
        fixed_u = {
            (m, a): jnp.asarray(u)
            for m, (_, axes) in enumerate(self.transport)
            for a, u, _, _, _ in axes
            if u is not None
        }
        W_u = {
            (m, a): jnp.asarray(W)
            for m, (_, axes) in enumerate(self.transport)
            for a, _, _, ci, W in axes
            if W is not None
        }
        ctrl_u = {(m, a): ci for m, (_, axes) in enumerate(self.transport) for a, _, _, ci, _ in axes if ci is not None}
        W_k = {i: jnp.asarray(w) for i, w in self.k_weights.items()}
        k_fixed = [k if isinstance(k, float) else jnp.asarray(k) for k in self.k_fixed]
        ghosts = self.ghosts
        wall = {}  # reflecting axes: no diffusive flux through the two end faces
        for a in range(self.dim):
            if modes[a] == REFLECTING:
                f = np.arange(self.shape[2 - a] + 1)
                wall[a] = jnp.asarray(np.where((f == 0) | (f == self.shape[2 - a]), 0.0, 1.0))
        groups = []  # each motion's rows of the state: a slice when contiguous
        for members, _ in self.transport:
            lo, hi = int(members[0]), int(members[-1]) + 1
            contiguous = list(members) == list(range(lo, hi))
            groups.append((slice(lo, hi) if contiguous else np.asarray(members), [int(i) for i in members]))
        entries = [
            [(int(s), float(self.stoich[r, s])) for s in np.flatnonzero(self.stoich[r])]
            for r in range(len(self.k_fixed))
        ]
        ns = self.x0.shape[0]

        def slope_of(a, b):
            if limiter == 0:
                return jnp.zeros_like(a)
            pos = a * b > 0.0
            if limiter == 1:
                s = jnp.where(jnp.abs(a) < jnp.abs(b), a, b)
            else:
                s = _van_leer()(jnp.where(pos, a, 1.0), jnp.where(pos, b, 1.0))
            return jnp.where(pos, s, 0.0)

        def axis_rate(x, u, D, a):
            """-(F_{i+1/2} - F_{i-1/2}) / h along spatial axis a; x [m, NZ, NY, NX]."""
            ax = _PERM_AXIS[a]
            xl = jnp.moveaxis(x, ax, -1)
            ul = jnp.moveaxis(u, ax - 1, -1)[None]
            idx, mask = ghosts[a]
            n = xl.shape[-1]

            def ghost(i):
                j = int(idx[i])
                return xl[..., j : j + 1] if mask[i] else jnp.zeros(xl.shape[:-1] + (1,))

            cell = jnp.concatenate([ghost(0), ghost(1), xl, ghost(n + 2), ghost(n + 3)], axis=-1)
            slope = slope_of(cell[..., 1:-1] - cell[..., :-2], cell[..., 2:] - cell[..., 1:-1])
            left = cell[..., 1:-2] + 0.5 * slope[..., :-1]
            right = cell[..., 2:-1] - 0.5 * slope[..., 1:]
            flux = jnp.where(ul > 0.0, ul * left, ul * right)
            diff = D[:, None, None, None] * (cell[..., 2:-1] - cell[..., 1:-2]) / h[a]
            if a in wall:
                diff = diff * wall[a]
            flux = flux - diff
            return jnp.moveaxis(-(flux[..., 1:] - flux[..., :-1]) / h[a], -1, ax)

        def rhs(x, inputs, j, params):
            mats, consts, D = params
            terms = [[] for _ in range(ns)]
            for m, (rows, members) in enumerate(groups):
                xm = x[rows]
                acc = None
                for a in range(self.dim):
                    if (m, a) in fixed_u:
                        u = fixed_u[(m, a)]
                    elif (m, a) in ctrl_u:
                        ci = ctrl_u[(m, a)]
                        u = W_u[(m, a)] @ (mats[ci] @ inputs[f"tw{ci}"][j])
                    else:
                        u = inputs[f"u{m}_{a}"][j]
                    rate = axis_rate(xm, u, D[rows], a)
                    acc = rate if acc is None else acc + rate
                if acc is not None:
                    for i, s_ in enumerate(members):
                        terms[s_].append(acc[i])
            for r, ent in enumerate(entries):
                ci = self.k_controls.get(r)
                if ci is None:
                    k = k_fixed[r]
                elif ci in W_k:
                    k = W_k[ci] @ (mats[ci] @ inputs[f"tw{ci}"][j])
                else:
                    k = consts[ci]
                a_, b_ = self.reactants[r]
                rate = k * x[a_]
                if b_ >= 0:
                    rate = rate * x[b_]
                for s_, v in ent:
                    terms[s_].append(v * rate)
            zero = jnp.zeros(x.shape[1:])
            return jnp.stack([_sum(t) if t else zero for t in terms])

        def step(carry, inputs, params):
            x, fields = carry
            dt = inputs["dt"]
            acc = jnp.zeros_like(x)
            kk = None
            for j, (c, b) in enumerate(zip(rk_c, rk_b)):
                stage = x if c == 0.0 else x + (c * dt) * kk
                kk = rhs(stage, inputs, j, params)
                acc = acc + b * kk
            x = x + dt * acc
            if fields is not None:
                slot = inputs["fslot"]
                hit = slot >= 0
                safe = jnp.maximum(slot, 0)
                fields = fields.at[safe].set(jnp.where(hit, x, fields[safe]))
            mass = jnp.sum(x, axis=(1, 2, 3)) * volume
            return (x, fields), mass

        def run(p):
            mats, consts = {}, {}
            for i, (c, s) in enumerate(zip(controls, slices)):
                if isinstance(c, ControlField):
                    v = p[s].reshape(c.values.shape)
                    if "t" in c.axes:
                        v = jnp.moveaxis(v, c.axes.index("t"), -1)
                    mats[i] = v.reshape(c.n_space, c.n_time)
                else:
                    consts[i] = p[s][0]
            D = jnp.asarray(self.D)
            for i, members, d_inh in self.D_controls:
                D = D.at[members].set(d_inh + consts[i])
            params = (mats, consts, D)

            def chunk_body(carry, xs_chunk):
                return lax.scan(lambda cy, inp: step(cy, inp, params), carry, xs_chunk)

            x0 = jnp.asarray(self.x0)
            fields0 = jnp.zeros((len(fields_at),) + x0.shape) if fields_at else None
            if fields_at:
                start = [i for i, s in enumerate(fields_at) if s < self.steps.n_outputs_at_start]
                for i in start:
                    fields0 = fields0.at[i].set(x0)
            body = jax.checkpoint(chunk_body) if self.checkpoint else chunk_body
            (_, fields), masses = lax.scan(body, (x0, fields0), xs)
            masses = masses.reshape((n_chunks * chunk, ns))[:n_steps]
            m0 = jnp.sum(x0, axis=(1, 2, 3)) * volume
            return jnp.concatenate([m0[None], masses])[self._mass_rows()], fields

        return run

    def _mass_rows(self) -> np.ndarray:
        """Row of each output time in [initial, after step 0, after step 1, ...]."""
        rows = np.zeros(len(self.times), dtype=np.int64)
        for i, s in enumerate(self.steps.slot):
            if s >= 0:
                rows[s] = i + 1
        return rows

    def function(self, fields_at=()):
        """``f(p) -> (masses [n_out, ns], fields [len(fields_at), ns, NZ, NY, NX] or None)``: the
        pure JAX function of the control vector (for jit, grad), on the fine grid; ``fields_at``
        lists the output indices whose fields it returns."""
        key = ("run", tuple(fields_at))
        if key not in self._compiled:
            self._compiled[key] = self._functions(tuple(fields_at))
        return self._compiled[key]

    def masses(self, p=None) -> np.ndarray:
        """Masses [n_out, ns] at every output time for control vector ``p`` (default: the
        controls' own values) [mass]."""
        jax, jnp = jax_module()
        p = self.controls.vector() if p is None else np.asarray(p, dtype=np.float64)
        f = self._jitted("masses", lambda q: self.function()(q)[0])
        return np.asarray(f(jnp.asarray(p)))

    def fields(self, p=None) -> np.ndarray:
        """Concentrations [n_out, ns, *grid.shape] on the output grid at every output time."""
        return self.outputs(p)[1]

    def outputs(self, p=None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`masses` and :meth:`fields` together, from one compiled function (one JAX
        compilation where calling both compiles two)."""
        jax, jnp = jax_module()
        p = self.controls.vector() if p is None else np.asarray(p, dtype=np.float64)
        f = self._jitted("outputs", self.function(tuple(range(len(self.times)))))
        masses, fine = f(jnp.asarray(p))
        return np.asarray(masses), np.stack([self.coarse(x) for x in np.asarray(fine)])

    def coarse(self, x: np.ndarray) -> np.ndarray:
        """Block means of a fine field [ns, NZ, NY, NX] on the output grid [ns, *grid.shape]."""
        r = self.fv.refine
        ns, nz, ny, nx = x.shape
        rz, ry, rx = [r if a < self.dim else 1 for a in (2, 1, 0)]
        out = x.reshape(ns, nz // rz, rz, ny // ry, ry, nx // rx, rx).mean(axis=(2, 4, 6))
        return out.reshape((ns,) + out.shape[4 - self.dim :])

    def _jitted(self, name, fun):
        if name not in self._compiled:
            jax, _ = jax_module()
            self._compiled[name] = jax.jit(fun)
        return self._compiled[name]

    @property
    def n_steps(self) -> int:
        return int(len(self.steps.t))

    def resource_estimate(self):
        """:func:`adrswarm.resources.gradient_estimate` of one value-and-gradient evaluation."""
        from adrswarm.resources import gradient_estimate

        return gradient_estimate(
            self.scenario, self.memory_bytes(), int(np.prod(self.shape)), self.n_steps, self.checkpoint, self.chunk
        )

    def memory_bytes(self) -> int:
        """Estimated memory of one value-and-gradient evaluation [bytes] (:func:`memory_estimate`)."""
        return memory_estimate(
            int(np.prod(self.shape)),
            self.x0.shape[0],
            self.n_steps,
            len(self.rk_c),
            self.chunk,
            whole=not self.checkpoint,
        )
