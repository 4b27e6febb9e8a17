r"""The finite-volume method of the macro model (``method="fv"``, the default): eq. (7) on grids.

    dx_s/dt + div(v_s x_s) = D_s lap(x_s) + R_s(K, x)                                  (7)

Two schemes, chosen by ``FiniteVolumeOptions.advection``:

**Co-moving** (every mobile species shares one uniform, constant velocity ``v``). Stationary
species live on a fixed grid of cell size ``h`` over the domain; mobile species on a grid of the
same cell size that moves with ``v``, so advection is exact: after time ``t`` the robot grid sits
``v t / h`` cells further on, a whole number plus a fraction ``f``. Uniform diffusion on the
moving grid is the exact semi-discrete heat flow ``exp(D dt L_h)`` (``L_h`` the 3-point
Laplacian per axis; entries ``e^{-2r} I_n(2r)``, ``r = D dt / h^2``), unconditionally stable,
positive and mass conserving, applied axis by axis. Reactions couple the two grids through their
overlaps: a robot cell covers fixed cells with volume fractions ``1 - f`` and ``f`` per axis, and
each overlap reacts with its own pair of cell values, so reaction terms are exact integrals of the
piecewise-constant fields and every conservation law of the stoichiometry holds to rounding.
Transport (shift + diffusion) and reactions are split (Strang by default); reactions are
integrated by Heun (RK2) or classical RK4. An output time between two steps gets one partial
step taken on a copy of the state. Open axes are free space: the robot grid reaches ``margin``
standard deviations of the total spread beyond the initial robots (and as far as the discrete
stencil's tail), robots may leave the domain (they keep their mass, and there are no stationary
species out there). Reflecting walls are allowed across axes the flow does not move along.

**Flux** (any velocity field, and networks in which stationary species create mobile ones).
Every species on the fixed grid; conservative MUSCL upwind fluxes
``v.n x`` at cell faces (so the ``- x div v`` part of ``div(v x)`` is carried exactly), central
diffusive fluxes, local reactions, all integrated together by Heun or RK4 under a Courant limit.

Mass: the ``mass`` variable is the total of each species in the model; the concentration on the
output grid covers the domain only, so robots that left an open domain count in ``mass`` but not
in ``concentration``.

Modules: ``plan`` (scheme, cell size, step), ``diffusion`` (exact heat flow), ``grid`` (refined
fields, block means), ``reactions`` (the network as the kernels read it), ``comoving`` and
``flux`` (the two schemes), ``compiled`` (numba code), ``run`` (``check`` and ``run``).
See docs/model.md section 8.
"""
