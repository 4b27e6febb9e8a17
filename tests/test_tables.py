"""Tables (fields given as data): exact interpolation, the compiled lookup against numpy,
validation with one-line messages, units, and the TOML and NetCDF round trips."""

import numpy as np
import pytest
from cf_units import Unit

from adrswarm.expression import OP_TABLE
from adrswarm.interpreter import eval_block, eval_program
from adrswarm.tables import (
    Table,
    TableError,
    TableSpec,
    conversion,
    pack,
    parse_units,
    read_netcdf,
    to_dataset,
)

RNG = np.random.default_rng(7)


def lookup(data, base, q, t):
    """The table packed at ``data[base:]`` at point q [d] and time t, as a program reads it: a
    one-instruction program through :func:`eval_program` (which inlines ``packed_at``), the
    kernel the warm-up has compiled, rather than ``packed_at`` compiled on its own for the test."""
    ops, args = np.array([OP_TABLE], dtype=np.int64), np.array([base], dtype=np.int64)
    return eval_program(ops, args, _writeable(data), np.ascontiguousarray(q, dtype=np.float64), t, np.empty(2))


def _writeable(data):
    """``data`` as the kernels get it in a run: a writeable float64 array (``Table.packed()`` is
    read-only, and numba compiles a kernel again for a read-only argument)."""
    return data if data.flags.writeable else data.copy()


def block_lookup(data, base, pts, t):
    """The same table at every row of ``pts`` [n, 3] at once, as a block program reads it: one
    ``OP_TABLE`` instruction through :func:`eval_block` (which inlines ``packed_block``)."""
    code = np.array([[OP_TABLE, 3, 0, base, 0, 0]], dtype=np.int64)
    regs = np.zeros((6, len(pts)))  # rows 0-2 the points, 3 the table's value, 4-5 spare
    regs[:3] = pts.T
    eval_block(code, 0, 1, _writeable(data), t, regs, len(pts))
    return regs[3].copy()


def multilinear(x, y, t):
    """Linear in each axis separately: multilinear interpolation reproduces it exactly."""
    return 1.5 + 2.0 * x - 3.0 * y + 0.25 * t + 0.1 * x * y - 0.02 * y * t + 0.003 * x * y * t


def linear_table(**kw):
    xs, ys, ts = np.array([0.0, 1.0, 3.5, 4.0]), np.array([-2.0, 0.5, 2.0]), np.array([0.0, 5.0, 10.0])
    X, Y, T = np.meshgrid(xs, ys, ts, indexing="ij")
    return Table(("x", "y", "t"), (xs, ys, ts), multilinear(X, Y, T), **kw)


def test_linear_reproduces_a_multilinear_function_exactly():
    table = linear_table()
    points = RNG.uniform([0.0, -2.0], [4.0, 2.0], size=(400, 2))
    for t in (0.0, 2.3, 5.0, 9.99, 10.0):
        exact = multilinear(points[:, 0], points[:, 1], t)
        # exact up to float64 rounding of a few operations on values of order 10
        np.testing.assert_allclose(table.evaluate(points, t), exact, rtol=0, atol=1e-13)


def test_linear_derivative_is_the_slope_of_the_cell():
    table = linear_table()
    points = RNG.uniform([0.0, -2.0], [4.0, 2.0], size=(200, 2))
    t = 3.0
    dx = 2.0 + 0.1 * points[:, 1] + 0.003 * points[:, 1] * t
    dy = -3.0 + 0.1 * points[:, 0] - 0.02 * t + 0.003 * points[:, 0] * t
    np.testing.assert_allclose(table.evaluate(points, t, ("x",)), dx, atol=1e-12)
    np.testing.assert_allclose(table.evaluate(points, t, ("y",)), dy, atol=1e-12)
    # the clamped extension is flat: no slope outside
    assert table.evaluate(np.array([[5.0, 0.0]]), t, ("x",))[0] == 0.0


def test_constant_reproduces_a_step_and_holds_the_last_node():
    table = Table(("t",), (np.array([0.0, 1.0, 2.5]),), np.array([3.0, -1.0, 7.0]), interpolation="constant")
    times = np.array([-1.0, 0.0, 0.5, 0.999999, 1.0, 2.0, 2.5, 100.0])
    expected = [3.0, 3.0, 3.0, 3.0, -1.0, -1.0, 7.0, 7.0]  # node i on [c_i, c_{i+1}); last from c_{n-1} on
    got = [table.evaluate(np.zeros((1, 2)), t)[0] for t in times]
    assert got == expected
    assert table.evaluate(np.zeros((1, 1)), 0.7, ("t",))[0] == 0.0


def test_clamp_reads_the_nearest_edge():
    table = Table(("x",), (np.array([0.0, 1.0]),), np.array([2.0, 4.0]))
    np.testing.assert_array_equal(table.evaluate(np.array([[-5.0], [0.5], [9.0]])), [2.0, 3.0, 4.0])


@pytest.mark.parametrize("interpolation", ["linear", "constant"])
@pytest.mark.parametrize("derivative", [(), ("x",), ("y", "t")])
def test_compiled_lookup_equals_numpy(interpolation, derivative):
    table = linear_table(interpolation=interpolation)
    data = np.concatenate([np.full(5, 9.0), pack(table, derivative)])  # at an offset, as in a program
    # inside, outside, and exactly on nodes
    points = np.vstack([RNG.uniform([-1.0, -3.0], [5.0, 3.0], size=(300, 2)), [[1.0, 0.5], [4.0, 2.0], [0.0, -2.0]]])
    for t in (-1.0, 0.0, 5.0, 7.5, 12.0):
        want = table.evaluate(points, t, derivative)
        got = np.array([lookup(data, 5, q, t) for q in points])
        np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("interpolation", ["linear", "constant"])
def test_evenly_spaced_axes_find_their_cell_at_and_beside_every_node(interpolation):
    """Evenly spaced axes compute the cell from 1 / spacing (0.1 is not a float64): at each
    node and one ulp to either side the cell must be the one bisection finds."""
    xs = np.linspace(0.0, 1.0, 11)  # evenly spaced
    table = Table(("x",), (xs,), RNG.normal(size=11), interpolation=interpolation)
    u = np.concatenate([xs, np.nextafter(xs, -np.inf), np.nextafter(xs, np.inf)])
    data = table.packed()
    got = np.array([lookup(data, 0, np.array([v]), 0.0) for v in u])
    np.testing.assert_allclose(got, table.evaluate(u[:, None]), rtol=1e-14, atol=1e-14)  # a few ulps of the weight


def test_compiled_lookup_reads_zero_beyond_the_points_dimension():
    table = Table(("x", "z"), (np.array([0.0, 2.0]), np.array([0.0, 1.0])), np.array([[1.0, 5.0], [3.0, 9.0]]))
    # a 1-D point: z reads 0
    assert lookup(pack(table), 0, np.array([1.0]), 0.0) == pytest.approx(2.0)


def test_with_values_keeps_the_grid_and_validates():
    table = linear_table()
    other = table.with_values(np.arange(table.values.size, dtype=float))
    assert other.shape == table.shape and other.axes == table.axes
    assert other != table and other == table.with_values(np.arange(table.values.size, dtype=float))
    assert hash(other) == hash(table.with_values(np.arange(table.values.size, dtype=float)))
    with pytest.raises(TableError, match="36 entries"):
        table.with_values(np.zeros(5))
    with pytest.raises(TableError, match="finite"):
        table.with_values(np.full(table.values.size, np.nan))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"axes": ("x", "w"), "coords": ([0, 1], [0, 1]), "values": np.zeros((2, 2))}, "distinct names among"),
        ({"axes": ("t", "x"), "coords": ([0, 1], [0, 1]), "values": np.zeros((2, 2))}, "in the order x, y, z, t"),
        ({"axes": ("x",), "coords": ([0, 2, 1],), "values": np.zeros(3)}, "strictly increasing, got 2 then 1"),
        ({"axes": ("x",), "coords": ([0, 1, 1],), "values": np.zeros(3)}, "strictly increasing"),
        ({"axes": ("x",), "coords": ([0, np.inf],), "values": np.zeros(2)}, "x must be finite"),
        (
            {"axes": ("x",), "coords": ([0, 1],), "values": [1.0, np.nan]},
            r"values must be finite, got nan at index \[1\]",
        ),
        (
            {"axes": ("x", "y"), "coords": ([0, 1], [0, 1, 2]), "values": np.zeros((3, 2))},
            r"values must have shape \[2, 3\]",
        ),
        ({"axes": ("x",), "coords": ([0, 1],), "values": [1, 2], "interpolation": "cubic"}, "interpolation must be"),
        ({"axes": ("x",), "coords": ([0, 1],), "values": [1, 2], "outside": "wrap"}, "outside must be"),
        ({"axes": ("x",), "coords": ([0, 1], [0, 1]), "values": [1, 2]}, "1 axes need 1 coordinate arrays"),
    ],
)
def test_invalid_tables_are_refused_in_one_line(kwargs, message):
    with pytest.raises(TableError, match=message) as info:
        Table(**kwargs)
    assert "\n" not in str(info.value)


def test_coverage_with_outside_error():
    table = Table(("x", "t"), ([0.0, 10.0], [0.0, 5.0]), np.zeros((2, 2)), outside="error")
    assert table.coverage_problems([0.0], [10.0], 5.0) == []
    (problem,) = table.coverage_problems([0.0], [10.0], 6.0)
    assert "does not cover the run (0 .. 6)" in problem
    (problem,) = table.coverage_problems([-1.0], [10.0], 5.0)
    assert "the domain along x (-1 .. 10)" in problem
    # clamp covers everything; a piecewise-constant table covers everything above its first node
    assert Table(("x",), ([5.0, 6.0],), [1.0, 2.0]).coverage_problems([0.0], [10.0], 1.0) == []
    step = Table(("t",), ([0.0, 1.0],), [1.0, 2.0], interpolation="constant", outside="error")
    assert step.coverage_problems([0.0], [1.0], 100.0) == []
    # an axis the domain does not have
    assert (
        "which a 1-D domain does not have"
        in Table(("y",), ([0.0, 1.0],), [1, 2], outside="error").coverage_problems([0.0], [1.0], 1.0)[0]
    )


@pytest.mark.parametrize(
    "text", ["m/s", "m s-1", "km/h", "ft/min", "m^2/s", "m2 s-1", "1/s", "s-1", "mi/h", "m**2/s", "cm.s-1", "1"]
)
def test_units_agree_with_udunits(text):
    lp, tp, factor = parse_units(text)
    si = Unit("m").__pow__(lp) * Unit("s").__pow__(tp) if (lp or tp) else Unit("1")
    assert Unit(text.replace("**", "^")).convert(1.0, si) == pytest.approx(factor, rel=1e-12)


def test_units_convert_to_the_scenarios_and_refuse_unknown_ones():
    assert conversion("km/h", "m", "s")[2] == pytest.approx(1000 / 3600)
    assert conversion("m/s", "ft", "min")[2] == pytest.approx(60 / 0.3048)
    assert conversion("furlong", "furlong", "s") == (1, 0, 1.0)  # identical spelling converts by 1
    with pytest.raises(TableError, match="unknown unit 'knot'"):
        parse_units("knot")
    with pytest.raises(TableError, match="cannot be converted"):
        conversion("m/s", "furlong", "s")


def test_spec_round_trip_and_unit_conversion():
    table = linear_table(interpolation="constant", outside="error")
    spec = TableSpec(**table.to_spec())
    assert spec.table() == table
    # coordinates in km and minutes, values in km/h, into a metre-second scenario
    converted = TableSpec(
        axes=["x", "t"],
        x=[0.0, 1.0],
        t=[0.0, 2.0],
        values=[[0.0, 3.6], [7.2, 36.0]],
        units="km/h",
        coordinate_units={"x": "km", "t": "min"},
    ).table("m", "s")
    np.testing.assert_allclose(converted.coords[0], [0.0, 1000.0])
    np.testing.assert_allclose(converted.coords[1], [0.0, 120.0])
    np.testing.assert_allclose(converted.values, [[0.0, 1.0], [2.0, 10.0]])
    assert converted.units == "m/s" and converted.dimension == (1, -1)


@pytest.mark.parametrize(
    "spec, message",
    [
        ({"axes": ["x"], "values": [1.0, 2.0]}, r"axis x needs its coordinates"),
        ({"axes": ["x"], "x": [0.0, 1.0], "y": [0.0], "values": [1.0, 2.0]}, "y is given but is not in axes"),
        ({"axes": ["x"], "x": [0.0, 1.0], "values": [[1.0], [2.0, 3.0]]}, "values must be"),
        ({"axes": ["x"], "x": [0.0, 1.0], "values": [1.0, 2.0], "coordinate_units": {"x": "s"}}, "not a length"),
        ({"axes": ["x"], "x": [0.0, 1.0], "values": [1.0, 2.0], "units": "parsec"}, "unknown unit 'parsec'"),
        ({"file": "missing.nc", "variable": "u"}, "does not exist"),
        ({"file": "missing.nc"}, "needs variable"),
        ({"axes": ["x"], "x": [0.0, 1.0], "values": [1.0, 2.0], "variable": "u"}, "only for a table read from a file"),
    ],
)
def test_invalid_specs_are_refused_in_one_line(spec, message):
    with pytest.raises(TableError, match=message) as info:
        TableSpec(**spec).table()
    assert "\n" not in str(info.value)


def test_netcdf_round_trip(tmp_path):
    xs, ys, ts = np.linspace(0.0, 2.0, 5), np.linspace(0.0, 1.0, 3), np.array([0.0, 1.0])
    X, Y, T = np.meshgrid(xs, ys, ts, indexing="ij")
    u = Table(("x", "y", "t"), (xs, ys, ts), multilinear(X, Y, T), units="m s-1")
    v = u.with_values(-u.values)
    ds = to_dataset(
        {"u": u, "v": v},
        {"x": "km", "y": "km", "t": "minutes since 2026-05-01 00:00:00"},
        standard_names={"u": "eastward_wind", "v": "northward_wind"},
    )
    # CF order is t, y, x: the reader puts the axes back into x, y, z, t order
    ds.transpose("t", "y", "x").to_netcdf(tmp_path / "wind.nc", engine="h5netcdf")
    back, units, value_units = read_netcdf(tmp_path / "wind.nc", "northward_wind")
    assert back.axes == ("x", "y", "t") and units == {"x": "km", "y": "km", "t": "minutes"}
    assert value_units == "m s-1"
    np.testing.assert_array_equal(back.values, v.values)
    table = TableSpec(file=str(tmp_path / "wind.nc"), variable="eastward_wind").table("m", "s")
    np.testing.assert_allclose(table.coords[0], xs * 1000.0)
    np.testing.assert_allclose(table.coords[2], ts * 60.0)
    np.testing.assert_array_equal(table.values, u.values)
    with pytest.raises(TableError, match="no variable named or with standard_name 'air_temperature'"):
        read_netcdf(tmp_path / "wind.nc", "air_temperature")


# ---- tables inside expressions: the numpy, postfix and block forms agree, derivatives are exact
from adrswarm.expression import N_AXES, BlockProgram, Expression, ExpressionError  # noqa: E402


def _program_values(expr, pts, t):
    ops, args, consts = expr.program()
    stack = np.empty(len(ops) + 1)
    return np.array([eval_program(ops, args, consts, q, t, stack) for q in pts])


def _block_values(exprs, pts, t):
    program = BlockProgram.build(exprs)
    regs = np.zeros((program.n_rows, len(pts)))
    regs[: pts.shape[1]] = pts.T
    eval_block(program.code, 0, len(program.code), program.consts, t, regs, len(pts))
    return regs[N_AXES : N_AXES + len(exprs)]


def test_tables_in_expressions_agree_in_every_form():
    tables = {"w": linear_table(), "k": linear_table(interpolation="constant")}
    texts = ["w", "2 * w + k", "sin(w) * (x < 2) + k / 10", "w - (0.1 + 2 * x - 3 * y + 0.25 * t)"]
    exprs = [Expression.parse(text, tables) for text in texts]
    pts = np.vstack([RNG.uniform([-0.5, -2.5], [4.5, 2.5], size=(50, 2)), [[1.0, 0.5]]])
    for t in (0.0, 4.0, 11.0):
        block = _block_values(exprs, pts, t)
        for k, e in enumerate(exprs):
            want = e(pts, t)
            np.testing.assert_allclose(_program_values(e, pts, t), want, rtol=1e-14, atol=1e-13, err_msg=e.text)
            np.testing.assert_allclose(block[k], want, rtol=1e-14, atol=1e-13, err_msg=e.text)
    assert exprs[1].variables() == {"x", "y", "t"} and set(exprs[1].tables()) == {"w", "k"}


def test_a_linear_table_equals_its_expression_with_its_derivatives():
    table = linear_table()
    text = "1.5 + 2.0 * x - 3.0 * y + 0.25 * t + 0.1 * x * y - 0.02 * y * t + 0.003 * x * y * t"
    tab, formula = Expression.parse("w", {"w": table}), Expression.parse(text)
    pts = RNG.uniform([0.0, -2.0], [4.0, 2.0], size=(100, 2))
    for var in ("x", "y", "t"):
        np.testing.assert_allclose(tab.derivative(var)(pts, 3.0), formula.derivative(var)(pts, 3.0), atol=1e-12)
        np.testing.assert_allclose(
            _program_values(tab.derivative(var), pts, 3.0), formula.derivative(var)(pts, 3.0), atol=1e-12
        )
    # mixed second derivative of a bilinear cell is the xy coefficient; twice along x is 0
    np.testing.assert_allclose(tab.derivative("x").derivative("y")(pts, 2.0), 0.1 + 0.003 * 2.0, atol=1e-12)
    assert tab.derivative("x").derivative("x").is_constant
    assert Expression.parse("k", {"k": linear_table(interpolation="constant")}).derivative("x").is_constant


def test_an_unknown_table_name_is_refused():
    with pytest.raises(ExpressionError, match="unknown name 'wind'"):
        Expression.parse("wind + 1", {"w": linear_table()})


def test_a_field_of_tables_on_arrays_equals_its_numpy_reference():
    """VelocityField evaluates tables on arrays with the kernels' block code; the numpy form of
    each component is the reference (a table alone, and in arithmetic)."""
    from adrswarm.motion import VelocityField

    tables = {"w": linear_table(), "k": linear_table(interpolation="constant")}
    field = VelocityField.from_spec(["w", "0.5 * k + sin(x) * w", 1.5], tables)
    pts = RNG.uniform([-1.0, -3.0], [5.0, 3.0], size=(5000, 2))  # more than one block of 4096
    for t in (0.0, 6.0, 11.0):
        want = np.stack([c(pts, t) for c in field.components], axis=1)
        np.testing.assert_allclose(field(pts, t), want, rtol=1e-14, atol=1e-13)


@pytest.mark.parametrize("derivative", [(), ("x",), ("t",)])
def test_block_lookup_is_bit_identical_to_the_point_lookup(derivative):
    """eval_block reads a table with a lookup specialised by axis count and spacing (the time
    axis once per block, evenly spaced linear axes by arithmetic alone); it must give the very
    bits of the general per-point lookup, on every kind of table, inside, outside, on nodes
    and at NaN."""
    even = np.linspace(0.0, 4.0, 9)
    uneven = np.array([-2.0, 0.5, 2.0])
    ts = np.linspace(0.0, 10.0, 5)
    cases = [
        Table(("x", "y", "t"), (even, np.linspace(-2.0, 2.0, 5), ts), RNG.normal(size=(9, 5, 5))),
        Table(("x", "y", "t"), (even, uneven, ts), RNG.normal(size=(9, 3, 5))),
        Table(("x", "y"), (even, uneven), RNG.normal(size=(9, 3)), interpolation="constant"),
        Table(("x", "t"), (even, ts), RNG.normal(size=(9, 5)), interpolation="constant"),
        Table(("y",), (np.linspace(-2.0, 2.0, 4),), RNG.normal(size=4), interpolation="constant"),
        Table(("t",), (ts,), RNG.normal(size=5)),
        Table(("x", "y", "z", "t"), (even, uneven, np.array([0.0]), ts), RNG.normal(size=(9, 3, 1, 5))),
        Table(("x", "z"), (np.array([1.0]), np.linspace(0.0, 1.0, 3)), RNG.normal(size=(1, 3))),
    ]
    pts = np.vstack(
        [RNG.uniform([-1.0, -3.0, -0.5], [5.0, 3.0, 1.5], size=(300, 3)), [[0.5, 0.5, 0.0], [4.0, 2.0, 1.0]]]
    )
    pts = np.vstack([pts, [[np.nan, 0.0, 0.0]]])
    for table in cases:
        data = table.packed(tuple(a for a in derivative if a in table.axes))
        for t in (-1.0, 0.0, 2.5, 3.7, 10.0, 12.0):
            out = block_lookup(data, 0, pts, t)
            want = np.array([lookup(data, 0, q, t) for q in pts])
            np.testing.assert_array_equal(np.isnan(out), np.isnan(want))  # NaN where x is NaN and read
            finite = ~np.isnan(want)
            np.testing.assert_array_equal(out[finite].view(np.int64), want[finite].view(np.int64), err_msg=repr(table))
