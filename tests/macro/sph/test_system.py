"""The semi-discrete SPH system on array inputs: advection-diffusion of a Gaussian pulse against
the exact solution, divergent fields, and the lattice fast path against the pair search."""

import numpy as np
import pytest

from adrswarm.macro.sph.particles import ParticleSet
from adrswarm.macro.sph.smoothing import CubicSpline
from adrswarm.macro.sph.system import SPHSystem
from adrswarm.motion import VelocityField
from adrswarm.network import compile_network

INTEGRATORS = ["euler", "rk2", "rk4"]


def gaussian(points, t, D, v=8.2, s0=2.0):
    """Exact solution of dc/dt + v dc/dx = D lap c for a unit-mass Gaussian of std s0 [ft]."""
    dim = points.shape[1]
    s2 = s0**2 + 2 * D * t
    centre = np.zeros(dim)
    centre[0] = v * t
    r2 = ((points - centre) ** 2).sum(axis=1)
    return np.exp(-r2 / (2 * s2)) / (2 * np.pi * s2) ** (dim / 2)


def pulse_error(dim, D, h, integrator, dt, T=5.0, h0=2.0):
    """Relative L1 error at the particles after T [s] with smoothing length h [ft]."""
    L = 5 * np.sqrt(4.0 + 2 * D * T) + 2 * h
    field = VelocityField.from_spec([8.2] + [0.0] * (dim - 1))
    ps = ParticleSet.on_lattice(
        "flow", [0], np.full(dim, -L), np.full(dim, L), h / h0, lambda p: gaussian(p, 0.0, D)[:, None], [D], field
    )
    system = SPHSystem([ps], CubicSpline(h, dim), compile_network(["A"], [True], []))
    state = system.advance(system.initial_state(), 0.0, T, dt, integrator)
    exact = gaussian(system.world_positions(state, 0), T, D)
    return np.abs(state[0][0][:, 0] - exact).sum() / exact.sum()


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("D", [0.1, 1.0])
def test_gaussian_pulse_1d_matches_and_converges_as_h_squared(integrator, D):
    # dt ~ h^2 keeps the time error (Euler: ~ dt D^2 T / s^4 < 2e-4) well below the O(h^2) space
    # error, so the ratio measures the spatial order.
    e1 = pulse_error(1, D, 1.0, integrator, 0.01)
    e2 = pulse_error(1, D, 0.5, integrator, 0.0025)
    assert e1 < 0.02
    assert 3.0 < e1 / e2 < 5.0  # second order: 4


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("D", [0.1, 1.0])
def test_gaussian_pulse_2d_within_two_percent(integrator, D):
    assert pulse_error(2, D, 1.0, integrator, 0.02) < 0.02


@pytest.mark.slow
def test_gaussian_pulse_2d_converges_as_h_squared():
    e1 = pulse_error(2, 1.0, 1.0, "rk2", 0.01, T=2.0)
    e2 = pulse_error(2, 1.0, 0.5, "rk2", 0.0025, T=2.0)
    assert 3.0 < e1 / e2 < 5.0


def _expanding(D=0.0, a=0.2):
    """A Gaussian blob in the divergent field v = (a x, 0): div v = a."""
    field = VelocityField.from_spec([f"{a} * x", 0.0])
    c0 = lambda p: np.exp(-((p[:, 0] - 1.0) ** 2 + p[:, 1] ** 2) / 2.0)[:, None]  # noqa: E731
    ps = ParticleSet.on_lattice("flow", [0], (-9.0, -8.0), (11.0, 8.0), 0.5, c0, [D], field)
    return SPHSystem([ps], CubicSpline(1.0, 2), compile_network(["A"], [True], [])), c0


@pytest.mark.parametrize("integrator, tol", [("euler", 1e-3), ("rk2", 1e-5), ("rk4", 1e-9)])
def test_divergent_field_follows_characteristics_and_conserves_mass(integrator, tol):
    a, T = 0.2, 2.0
    system, c0 = _expanding(a=a)
    s0 = system.initial_state()
    m0 = system.masses(s0)[0]
    state = system.advance(s0, 0.0, T, 0.01, integrator)
    # Along x(t) = x0 e^{a t} the PDE with D = 0 reduces to dc/dt = -a c: c = c0(x0) e^{-a T}.
    # Euler's global error is ~ (a dt / 2) a T = 4e-4 of the value; rk2 ~ (a dt)^2 a T / 6.
    x0 = system.sets[0].points
    pos = system.world_positions(state, 0)
    np.testing.assert_allclose(pos[:, 0], x0[:, 0] * np.exp(a * T), rtol=tol, atol=tol)
    np.testing.assert_allclose(state[0][0][:, 0], c0(x0)[:, 0] * np.exp(-a * T), rtol=tol, atol=1e-12)
    # Mass sum x / n with n from the stretched lattice: conserved up to the lattice-sum error of
    # n at spacing 0.5 -> 0.75 h in x (n V - 1 = 5e-4 measured in the blob; mass off by 5.5e-4
    # with rk4) plus Euler's 4e-4 on c and on the volumes; 3e-3 bounds both.
    assert system.masses(state)[0] == pytest.approx(m0, rel=3e-3)


def test_uniform_field_without_divergence_term_is_rigid():
    system, _ = _expanding(a=0.0)
    assert system.sets[0].rigid and not system.sets[0].divergent
    sys2, _ = _expanding(a=0.3)
    assert not sys2.sets[0].rigid and sys2.sets[0].divergent


def _two_sets(use_lattice, velocity=(1.3, 0.4)):
    """Mobile A, B over stationary S, W: A + S -> B + S + W, B -> A; lattices of one spacing."""
    net = compile_network(["A", "B", "S", "W"], [True, True, False, False], [r for r in _reactions()])
    field = VelocityField.from_spec(list(velocity))
    bump = lambda p: np.exp(-((p - 2.0) ** 2).sum(axis=1) / 3.0)  # noqa: E731
    mob = ParticleSet.on_lattice(
        "m",
        [0, 1],
        (-9.0, -9.0),
        (13.0, 13.0),
        0.5,
        lambda p: np.stack([bump(p), 0 * bump(p)], axis=1),
        [0.05, 0.02],
        field,
    )
    sta = ParticleSet.on_lattice(
        "stationary",
        [2, 3],
        (0.0, 0.0),
        (12.0, 9.0),
        0.5,
        lambda p: np.stack([(p[:, 0] > 4) * 0.7, 0 * p[:, 0]], axis=1),
        [0.0, 0.0],
    )
    return SPHSystem([sta, mob], CubicSpline(1.0, 2), net, use_lattice=use_lattice)


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_remeshed_set_matches_rigid_set(integrator):
    # "1.3 + x - x" is numerically the uniform 1.3 but depends on x, so the set takes the general
    # path: positions integrated per particle, neighbours, densities and cross-set pairs found
    # again at every stage. It must give the rigid result up to round-off.
    rigid = _two_sets(True)
    moved = _two_sets(True, ("1.3 + x - x", 0.4))
    assert not moved.sets[1].rigid and not moved.pairs[0].lattice
    sr = rigid.advance(rigid.initial_state(), 0.0, 1.0, 0.05, integrator)
    sm = moved.advance(moved.initial_state(), 0.0, 1.0, 0.05, integrator)
    np.testing.assert_allclose(moved.world_positions(sm, 1), rigid.world_positions(sr, 1), atol=1e-12)
    for (xm, _), (xr, _) in zip(sm, sr):
        np.testing.assert_allclose(xm, xr, rtol=1e-9, atol=1e-13)
    assert moved.rebuilds >= 20 * (1 if integrator == "euler" else 4)


def _reactions():
    from adrswarm.network import Reaction

    return [Reaction.parse("A + S -> B + S + W", 2.0), Reaction.parse("B -> A", 0.5)]


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_lattice_stencil_equals_pair_search(integrator):
    fast, slow = _two_sets(True), _two_sets(False)
    assert fast.pairs[0].lattice and not slow.pairs[0].lattice
    sf = fast.advance(fast.initial_state(), 0.0, 3.0, 0.02, integrator)
    ss = slow.advance(slow.initial_state(), 0.0, 3.0, 0.02, integrator)
    for (xf, _), (xs, _) in zip(sf, ss):
        np.testing.assert_allclose(xf, xs, rtol=1e-10, atol=1e-14)
    assert slow.rebuilds > 1  # the sets moved past the skin, so the pair search ran again
    # Mass: A + B is conserved by the reactions (pointwise) and by diffusion where n is uniform;
    # the lattice is wide enough that the edges (where the harmonic-mean Laplacian is not
    # conservative) see < 1e-9 of the mass (measured drift 1e-11). S is untouched; W grows.
    m0, m1 = fast.masses(fast.initial_state()), fast.masses(sf)
    assert m1[0] + m1[1] == pytest.approx(m0[0] + m0[1], rel=1e-9)
    assert m1[2] == pytest.approx(m0[2], rel=1e-14) and m1[3] > 0


def test_sampling_takes_particle_values_where_they_sit_and_interpolates_elsewhere():
    system = _two_sets(True)
    state = system.advance(system.initial_state(), 0.0, 0.5, 0.05, "rk2")
    shift = state[1][1]
    on_mobile = system.world_positions(state, 1)[[40, 700]]  # two particles of the moving set
    off = on_mobile + 0.2
    pts = np.vstack([on_mobile, off])
    got = system.sample(state, pts)
    np.testing.assert_array_equal(got[[0, 1], :2], state[1][0][[40, 700]].T)
    # Off the lattice: eq. (13) summed directly with numpy over the moving set.
    g = system.geometry[1]
    r = np.linalg.norm(system.sets[1].points[None, :, :] + shift - off[:, None, :], axis=2)
    expected = (system.kernel.w(r) / g.n) @ state[1][0]
    np.testing.assert_allclose(got[[0, 1], 2:].T, expected, rtol=1e-12)
    # The general cell-list path agrees with the lattice shortcut.
    slow = _two_sets(False)
    slow.sets[1].grid = None
    np.testing.assert_allclose(slow.sample(state, pts), got, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("integrator, tol", [("euler", 5e-2), ("rk2", 5e-4), ("rk4", 1e-7)])
def test_time_dependent_uniform_field_moves_the_set_rigidly(integrator, tol):
    # v = (cos t, 0): a rigid set whose shift is integrated by the scheme; exact: sin(T).
    field = VelocityField.from_spec(["cos(t)", 0.0])
    ps = ParticleSet.on_lattice("flow", [0], (0.0, 0.0), (3.0, 3.0), 0.5, lambda p: p[:, :1] * 0 + 1.0, [0.0], field)
    system = SPHSystem([ps], CubicSpline(1.0, 2), compile_network(["A"], [True], []))
    assert system.sets[0].rigid
    T, dt = 2.0, 0.05
    state = system.advance(system.initial_state(), 0.0, T, dt, integrator)
    # Global error bounds: Euler dt/2 * T * max|v'| = 0.05 (measured 0.035); rk2 (Heun)
    # dt^2 T / 6 * max|v''| = 8e-4 (measured 1.9e-4); rk4 ~ dt^4 T max|v| / 120 (measured 2e-9).
    assert abs(state[0][1][0] - np.sin(T)) < tol
    np.testing.assert_array_equal(state[0][0], 1.0)


def test_product_of_a_mobile_species_appears_on_the_stationary_set():
    # A (mobile) -> W (stationary): no reactant of the reaction lives on the stationary set, so
    # every stationary particle interpolates A. W gains what A loses, up to the lattice-sum
    # error of the interpolation (< 2e-4 in 2-D, see the number density test).
    net = compile_network(["A", "W"], [True, False], [_reaction("A -> W", 0.7)])
    bump = lambda p: np.exp(-((p - 5.0) ** 2).sum(axis=1))[:, None]  # noqa: E731
    mob = ParticleSet.on_lattice(
        "m", [0], (-1.0, -1.0), (11.0, 11.0), 0.5, bump, [0.0], VelocityField.from_spec([1.0, 0.0])
    )
    sta = ParticleSet.on_lattice("stationary", [1], (-2.0, -2.0), (16.0, 12.0), 0.5, lambda p: 0 * p[:, :1], [0.0])
    system = SPHSystem([sta, mob], CubicSpline(1.0, 2), net)
    assert system.pairs[0].ab.gate_all
    state = system.advance(system.initial_state(), 0.0, 2.0, 0.01, "rk4")
    m0, m1 = system.masses(system.initial_state()), system.masses(state)
    assert m1[0] == pytest.approx(m0[0] * np.exp(-1.4), rel=1e-8)
    assert m1[1] == pytest.approx(m0[0] - m1[0], rel=2e-4)


def _reaction(eq, k):
    from adrswarm.network import Reaction

    return Reaction.parse(eq, k)


def periodic_gaussian(points, t, D, L, v=8.2, s0=2.0, centre=10.0):
    """Exact periodic solution on [0, L)^d: the sum of the images of the Gaussian pulse."""
    out = np.ones(len(points))
    s2 = s0**2 + 2 * D * t
    for a in range(points.shape[1]):
        x = points[:, a] - centre - (v * t if a == 0 else 0.0)
        out *= sum(np.exp(-((x + m * L) ** 2) / (2 * s2)) for m in range(-6, 7)) / np.sqrt(2 * np.pi * s2)
    return out


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("dim", [1, 2])
def test_periodic_pulse_matches_and_conserves_mass_exactly(dim, integrator):
    # The pulse crosses the 20 ft period twice in 5 s.
    L, D = 20.0, 0.5
    field = VelocityField.from_spec([8.2] + [0.0] * (dim - 1))
    ps = ParticleSet.on_lattice(
        "flow",
        [0],
        np.zeros(dim),
        np.full(dim, L - 0.5),
        0.5,
        lambda p: periodic_gaussian(p, 0.0, D, L)[:, None],
        [D],
        field,
    )
    period = (np.zeros(dim), np.full(dim, L))
    system = SPHSystem([ps], CubicSpline(1.0, dim), compile_network(["A"], [True], []), period=period)
    assert np.ptp(system.geometry[0].n) < 1e-12 * system.geometry[0].n[0]  # no edges: one n
    s0 = system.initial_state()
    state = system.advance(s0, 0.0, 5.0, 0.01, integrator)
    exact = periodic_gaussian(system.world_positions(state, 0), 5.0, D, L)
    # Measured 0.7 % (1-D) and 1.2 % (2-D), as in the open-space pulse tests.
    assert np.abs(state[0][0][:, 0] - exact).sum() / exact.sum() < 0.02
    # Uniform n: the harmonic-mean Laplacian conserves sum x / n exactly (round-off only).
    assert system.masses(state)[0] == pytest.approx(system.masses(s0)[0], rel=1e-13)
    # Sampling near the box's ends sees the images: the field is continuous across x = 0 = L.
    ends = system.sample(state, np.array([[1e-9] * dim, [L - 1e-9] * dim]))[0]
    assert ends[0] == pytest.approx(ends[1], rel=1e-6)


def test_periodic_cross_set_matches_a_wide_open_system():
    # A stationary target S on [0, 12) (periodic in x) and a swarm drifting in +x: the same as an
    # open system that repeats swarm and target three times along x, in its middle copy (the
    # outer copies' far edges are > 2 supports away and cut only negligible numerical tails).
    def build(periodic):
        net = compile_network(["A", "B", "S", "W"], [True, True, False, False], list(_reactions()))
        field = VelocityField.from_spec([1.3, 0.0])
        bump = lambda p: sum(  # noqa: E731
            np.exp(-((p[:, 0] - 4.0 - c) ** 2 + (p[:, 1] - 4.5) ** 2) / 2.0) for c in (-12.0, 0.0, 12.0)
        )
        stripe = lambda p: (np.mod(p[:, 0], 12.0) > 6.0) * 0.7  # noqa: E731
        if periodic:
            mob = ParticleSet.on_lattice(
                "m",
                [0, 1],
                (0.0, -6.0),
                (11.5, 15.0),
                0.5,
                lambda p: np.stack([bump(p), 0 * bump(p)], axis=1),
                [0.05, 0.02],
                field,
            )
            sta = ParticleSet.on_lattice(
                "stationary",
                [2, 3],
                (0.0, -6.0),
                (11.5, 15.0),
                0.5,
                lambda p: np.stack([stripe(p), 0 * p[:, 0]], axis=1),
                [0.0, 0.0],
            )
            period = ((0.0, -6.0), (12.0, 0.0))
            return SPHSystem([sta, mob], CubicSpline(1.0, 2), net, period=period)
        mob = ParticleSet.on_lattice(
            "m",
            [0, 1],
            (-12.0, -6.0),
            (23.5, 15.0),
            0.5,
            lambda p: np.stack([bump(p), 0 * bump(p)], axis=1),
            [0.05, 0.02],
            field,
        )
        sta = ParticleSet.on_lattice(
            "stationary",
            [2, 3],
            (-12.0, -6.0),
            (23.5, 15.0),
            0.5,
            lambda p: np.stack([stripe(p), 0 * p[:, 0]], axis=1),
            [0.0, 0.0],
        )
        return SPHSystem([sta, mob], CubicSpline(1.0, 2), net)

    per, wide = build(True), build(False)
    sp = per.advance(per.initial_state(), 0.0, 3.0, 0.02, "rk4")
    sw = wide.advance(wide.initial_state(), 0.0, 3.0, 0.02, "rk4")
    # Compare the periodic particles with the middle copy [0, 12) of the wide system.
    for si in range(2):
        xw = sw[si][0]
        pw = wide.sets[si].points
        middle = (pw[:, 0] >= -1e-9) & (pw[:, 0] < 12.0 - 1e-9)
        np.testing.assert_allclose(sp[si][0], xw[middle], rtol=1e-7, atol=1e-9)
