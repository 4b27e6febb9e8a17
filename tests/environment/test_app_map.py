"""The design page accepts an occupancy map: YAML and image uploaded together."""

from __future__ import annotations

import numpy as np
import pytest

from adrswarm.app.sources import load_map_upload
from adrswarm.environment.occupancy import write_pgm
from adrswarm.scenario import ScenarioError
from box_scenarios import box_scenario


def test_a_map_upload_becomes_the_scenario_map(tmp_path):
    pix = np.full((10, 10), 254, dtype=np.uint8)
    pix[4, 2:] = 0
    write_pgm(tmp_path / "a.pgm", pix)
    yaml = b"image: a.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
    s = load_map_upload(box_scenario(), {"arena.yaml": yaml, "a.pgm": (tmp_path / "a.pgm").read_bytes()})
    assert s.map is not None and not s.free_cells.reshape(10, 10)[5, 2:].any()
    with pytest.raises(ScenarioError, match="one .yaml file"):
        load_map_upload(box_scenario(), {"a.pgm": b""})
    with pytest.raises(ValueError, match="does not exist"):  # the image the YAML names is missing
        load_map_upload(box_scenario(), {"arena.yaml": yaml})
