"""The shipped LIGGGHTS reference packings load and are what their records say."""
import json

import numpy as np
import pytest

import dem_reference
from ensembles.errors import InvalidInputError


@pytest.mark.parametrize("pressure", dem_reference.available())
def test_shipped_packing_loads_and_matches_its_record(pressure):
    folder = dem_reference.reference(pressure)
    rec = json.loads((folder / "run.json").read_text())
    assert rec["status"] == "converged" and rec["liggghts_version"].startswith("LIGGGHTS")
    pk = dem_reference.load(folder)
    assert pk.n_grains == rec["grains"] and pk.n_contacts > pk.n_grains
    box = np.asarray(rec["final"]["box"])
    np.testing.assert_allclose(pk.box, box, rtol=1e-9)
    assert np.all(pk.positions >= pk.box[:, 0]) and np.all(pk.positions <= pk.box[:, 1])
    phi = np.sum(4 / 3 * np.pi * pk.radii ** 3) / np.prod(np.diff(pk.box, axis=1))
    assert abs(phi - rec["final"]["phi_walls"]) < 1e-3
    assert rec["final"]["q_over_p"] < 1e-2 and abs(rec["final"]["p_walls_Pa"] / pressure - 1) < 1e-2


def test_unknown_pressure_is_a_clear_error():
    with pytest.raises(InvalidInputError, match="no shipped reference packing"):
        dem_reference.reference(1.0)
