"""``adrswarm optimize --method gradient``: controls from text, the design saved, errors on one line."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner

pytest.importorskip("jax")

from adrswarm.adjoint.specs import parse_constant, parse_field, parse_limit  # noqa: E402
from adrswarm.cli import main  # noqa: E402
from adrswarm.scenarios import pollination  # noqa: E402


def test_specs():
    s = pollination()
    f = parse_field("v.flight.x=t4,x8,y3:1:8.2", s)
    assert f.axes == ("x", "y", "t") and f.values.shape == (8, 3, 4) and np.all(f.values == 8.2)
    assert f.target == ("velocity", "flight", 0) and np.allclose(f.coords[2], np.linspace(0, s.time.t_end, 5))
    k = parse_field("k=x4:0.5:60", s)
    assert k.target == ("rate", tuple(range(16))) and np.all(k.values == 10.0)
    c = parse_constant("D_act.flight=0:0.05:0.02", s)
    assert c.target == ("D_act", "flight") and c.value == 0.02
    assert parse_limit("eta_waste@6.2<=0.3").upper == 0.3
    for bad, match in [
        ("v.flight.q=x2:0:1", "v.MOTION.AXIS"),
        ("v.flight.x=x0:0:1", "cell count"),
        ("v.flight.x=x2:1:0", "LOW must be below HIGH"),
        ("k.99=x2:0:1", r"\[0, 15\]"),
        ("v.hover.x=x2:0:1", "no motion"),
    ]:
        with pytest.raises(ValueError, match=match):
            parse_field(bad, s)
    with pytest.raises(ValueError, match="OBJECTIVE<=BOUND"):
        parse_limit("eta_waste=0.3")


def test_optimize_gradient_command(tmp_path):
    out = tmp_path / "design.nc"
    args = [
        "optimize",
        "pollination",
        "-p",
        "t_end=0.6",
        "--objective",
        "mass[B1]@0.6",
        "--method",
        "gradient",
        "--field",
        "v.flight.x=x2,t2:1:8.2",
        "--constant",
        "k=0.5:60",
        "--refine",
        "1",
        "--budget",
        "3",
        "-o",
        str(out),
        "--no-progress",
    ]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    ds = xr.open_dataset(out)
    assert ds.attrs["method"] == "gradient" and 1 <= ds.sizes["evaluation"] <= 3
    assert ds["design_v_flight_x"].shape == (2, 2)
    r = CliRunner().invoke(main, args[:-3] + ["--field", "v.flight.q=x2:0:1", "-o", str(tmp_path / "x.nc")])
    assert r.exit_code != 0 and "v.MOTION.AXIS" in r.output
