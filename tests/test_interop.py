"""python-control interop: the margins' loop as StateSpace, checked with python-control's own margins."""

import numpy as np
import pytest

import jdsmc
import tuning
from jdsmc.output import to_statespace
from tuning.margins import loop_of

control = pytest.importorskip("control")  # in the test extra: installed in CI


def test_the_loop_as_statespace_gives_python_controls_own_margins_equal_to_ours():
    scn = jdsmc.load_scenario("robust")
    m = tuning.margins(scn)
    loop = loop_of(scn, scn.law, scn.params, width=m.width)
    ss = to_statespace(loop)
    assert ss.loop.dt == scn.T and ss.controller.dt == scn.T and ss.plant.dt == scn.T
    # the loop is the series connection -K P (python-control's own algebra)
    series = -(ss.controller * ss.plant)
    w = np.array([0.3, 2.0, 20.0])
    np.testing.assert_allclose(series(np.exp(1j * w * scn.T)), ss.loop(np.exp(1j * w * scn.T)), rtol=1e-8)
    gm, pm, _, _ = control.margin(ss.loop)
    # python-control reports the margin nearest in gain; ours are both sides (the paper's gains: -34 dB and +5.85 dB)
    assert min(abs(20 * np.log10(gm) - m.gain_db_upper), abs(20 * np.log10(gm) - m.gain_db_lower)) < 0.05
    assert np.isclose(pm, m.phase_deg, atol=0.2)
    closed = np.linalg.eigvals(ss.loop.A - ss.loop.B @ ss.loop.C)
    assert np.max(np.abs(closed)) < 1 and m.stable
