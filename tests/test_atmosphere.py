"""Operating points (docs/model.md §11): the ICAO atmosphere gives docs/model.md §2's point and the envelope's corners."""

import numpy as np
import pytest

from jdsmc import PitchPlant
from jdsmc.common import ConfigError
from jdsmc.plants import operating_plant, operating_point


def test_the_papers_point():
    a = float(operating_point(35.0, 1.0).V)  # Mach 1 at 35 km
    op = operating_point(35.0, 1950.0 / a)
    assert float(op.rho) == pytest.approx(8.46333e-3, rel=1e-6)
    assert float(op.a) == pytest.approx(308.299, abs=5e-4)  # docs/model.md §11 gives 6 digits
    assert float(op.mach) == pytest.approx(6.325, abs=5e-4)
    assert float(op.V) == pytest.approx(1950.0, rel=1e-12)
    assert float(op.Q) == pytest.approx(16090.9, rel=1e-5)


def test_the_default_envelope_corners():
    op = operating_point([45.0, 30.0], [5.0, 8.0])
    np.testing.assert_allclose(op.Q / 1e3, [2.61, 53.6], rtol=5e-3)


def test_the_plant_at_the_papers_point_is_spec_section_2():
    """docs/model.md §2 rounds rho to 8.4634e-3: the plant there agrees to that rounding (1e-5)."""
    p = operating_plant(35.0, 1950.0 / 308.29949587)
    ref = PitchPlant()
    np.testing.assert_allclose(np.asarray(p.A), np.asarray(ref.A), rtol=1e-5)
    np.testing.assert_allclose(np.asarray(p.B), np.asarray(ref.B), rtol=1e-5)
    np.testing.assert_allclose(np.asarray(p.A)[1], [-5.36368, -0.0687651], rtol=1e-5)


@pytest.mark.parametrize(("h", "M", "msg"), [
    (90.0, 6.0, r"altitude h = 90 km: must be finite and in \[-5, 81\] km"),
    (-6.0, 6.0, "altitude h = -6 km"),
    (float("nan"), 6.0, "altitude h = nan km"),
    (35.0, 0.0, "Mach M = 0: must be finite and > 0"),
    (35.0, -2.0, "Mach M = -2"),
])
def test_outside_the_model_is_one_clear_error(h, M, msg):
    with pytest.raises(ConfigError, match=msg):
        operating_point(h, M)
