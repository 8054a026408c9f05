"""Fixtures shared by the test modules."""
import pytest

import dem_reference


@pytest.fixture(scope="module")
def p55():
    """The shipped 55.5 Pa reference packing."""
    return dem_reference.load(dem_reference.reference(55.5))
