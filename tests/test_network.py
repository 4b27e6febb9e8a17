import numpy as np
import pytest

from adrswarm.network import NetworkError, Reaction, compile_network, parse_equation


def test_parse_bimolecular_with_right_only_product():
    r = Reaction.parse("B1 + U1 -> B1 + U1 + W", 2.5)
    assert r.reactants == ("B1", "U1")
    assert r.products == ("B1", "U1", "W")
    assert r.order == 2 and r.k == 2.5


def test_parse_coefficients_and_empty_side():
    assert parse_equation("2 A -> B") == (("A", "A"), ("B",))
    assert parse_equation("A -> 0") == (("A",), ())
    assert parse_equation("A->") == (("A",), ())


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("A + B + C -> D", "3 reactants"),
        ("A => B", "exactly one '->'"),
        ("A + x.y -> B", "cannot parse"),
        ("A + 0 B -> C", "must be between 1 and 16, got 0"),
        ("99999999999 B0 -> B1", "must be between 1 and 16, got 99999999999"),
        ("-> A", "0 reactants"),
    ],
)
def test_parse_errors(text, fragment):
    with pytest.raises(NetworkError, match=fragment):
        parse_equation(text)


def test_compiled_arrays_put_mobile_reactant_first():
    net = compile_network(["U", "B", "W"], [False, True, False], [Reaction.parse("U + B -> B + W", 3.0)])
    assert net.reactants.tolist() == [[1, 0]]
    assert net.products.tolist() == [[1, 2]]
    assert net.stoich.tolist() == [[-1.0, 0.0, 1.0]]
    assert net.k.dtype == np.float64 and net.reactants.dtype == np.int64


def test_unknown_species_is_rejected():
    with pytest.raises(NetworkError, match="unknown species 'C'"):
        compile_network(["A"], [True], [Reaction.parse("A -> C", 1.0)])


def test_rates_on_any_shape_match_mass_action():
    net = compile_network(
        ["A", "B", "C"],
        [True, True, True],
        [Reaction.parse("A + B -> C", 2.0), Reaction.parse("C -> A", 0.5), Reaction.parse("2 A -> B", 0.1)],
    )
    rng = np.random.default_rng(1)
    x = rng.uniform(size=(3, 4, 5, 6))
    a, b, c = x
    expected = np.stack([-2 * a * b + 0.5 * c - 2 * 0.1 * a * a, -2 * a * b + 0.1 * a * a, 2 * a * b - 0.5 * c])
    np.testing.assert_allclose(net.rates(x), expected, rtol=1e-13)
    np.testing.assert_allclose(net.rates(x[:, 0, 0, 0]), expected[:, 0, 0, 0], rtol=1e-13)
