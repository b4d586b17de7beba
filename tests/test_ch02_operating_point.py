"""Chapter 2 on a board whose operating point is not y0 = K u0 (a board file identified from a
capture with an offset): the levels of the steps and the inputs that hold them come from the
board file (u0 + (Y - y0)/K), the simulations are in the board's absolute units
(``labkit.design.pid.simulate_pid(..., operating_point=(u0, y0))``), and the handout's
3 V / 4 V / 5 V move to the board's operating point when its range cannot hold them.
"""

from __future__ import annotations

import json

import control
import nbformat
import numpy as np
import pytest

from labkit import boardzoo
from labkit.design import pi_targets, pid
from labkit.design.pid import DesignError


def _board(tmp_path, name, K, tau, u0, y0):
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps({"num": [K], "den": [tau, 1.0], "delay": 0.0, "u0": u0,
                                "y0": y0, "source": f"test: offset board {name}",
                                "model": "first", "units": {"t": "s", "u": "V", "y": "V"}}))
    return path


# ---- simulate_pid in absolute units -----------------------------------------------------

def test_simulate_pid_on_a_deviation_model_is_the_affine_plant():
    """y = y0 + G(u - u0): the loop on the deviation model with the operating point equals
    the same loop on an independent simulation of the affine plant (scipy's lfilter of the
    ZOH difference equation with the offset added), clamps in absolute u."""
    K, tau, h, u_op, y_op = 0.9, 0.3, 1e-3, 2.0, 7.5
    Gd = control.c2d(control.tf([K], [tau, 1.0]), h, "zoh")
    phi = np.exp(-h / tau)
    r = np.where(np.arange(8000) * h >= 0.5, 9.0, 8.0)
    u_start = u_op + (8.0 - y_op) / K
    res = pid.simulate_pid(Gd, 1.2, 0.08, Ts=h, r=r, u0=u_start, bumpless=True,
                           umin=-3.0, umax=4.5, aw="clamp", operating_point=(u_op, y_op))
    # the affine plant stepped by hand with the controller's own u: y(k+1) = phi y + K(1-phi)(u - u0) + ...
    y = np.empty(r.size)
    y[0] = 8.0
    for k in range(r.size - 1):
        y[k + 1] = y_op + phi * (y[k] - y_op) + K * (1 - phi) * (res.u[k] - u_op)
    assert np.max(np.abs(res.y - y)) < 1e-9
    assert res.y[0] == pytest.approx(8.0, abs=1e-12)          # started in equilibrium at 8
    assert res.u.max() <= 4.5 and res.u.min() >= -3.0
    assert res.y[-1] == pytest.approx(9.0, abs=1e-6)          # integral action on the level
    assert res.u[-1] == pytest.approx(u_op + (9.0 - y_op) / K, abs=1e-6)


def test_simulate_pid_operating_point_at_the_origin_changes_nothing():
    Gd = control.c2d(control.tf([1.3], [0.2, 1.0]), 1e-3, "zoh")
    r = np.full(500, 2.0)
    a = pid.simulate_pid(Gd, 1.0, 0.1, Ts=1e-3, r=r, u0=0.5)
    b = pid.simulate_pid(Gd, 1.0, 0.1, Ts=1e-3, r=r, u0=0.5, operating_point=(0.0, 0.0))
    assert np.array_equal(a.y, b.y) and np.array_equal(a.u, b.u)


def test_simulate_pid_refuses_a_bad_operating_point():
    Gd = control.c2d(control.tf([1.3], [0.2, 1.0]), 1e-3, "zoh")
    with pytest.raises(DesignError, match="operating_point"):
        pid.simulate_pid(Gd, 1.0, 0.1, Ts=1e-3, r=np.ones(10), operating_point=(1.0,))
    integ = control.c2d(control.tf([1.0], [1.0, 0.0]), 1e-3, "zoh")
    with pytest.raises(DesignError, match="integrator"):
        pid.simulate_pid(integ, 1.0, 0.1, Ts=1e-3, r=np.ones(10), operating_point=(1.0, 2.0))


# ---- chapter2_levels ----------------------------------------------------------------------

def test_levels_kept_when_the_board_holds_them():
    lv = pid.chapter2_levels(1.2592, 1.0, 6.0)
    assert (lv.low, lv.mid, lv.high) == (3.0, 4.0, 5.0) and not lv.moved
    assert lv.u_at(5.0) == pytest.approx(1.0 + (5.0 - 6.0) / 1.2592)
    assert lv.rest == pytest.approx(6.0 - 1.2592)
    assert "kept" in lv.sentence()


def test_levels_move_to_the_operating_point_when_the_range_cannot_hold_them():
    # K = 0.7, u0 = 5, y0 = 0: at u = 13.5 (the amplifier less 10 %) the output is 5.95 - 3.5 < 5
    lv = pid.chapter2_levels(0.7, 5.0, 0.0)
    assert lv.moved and (lv.low, lv.mid, lv.high) == (0.0, 1.0, 2.0)
    assert "moved" in lv.sentence() and "y0 = 0" in lv.sentence()
    for level in (lv.low, lv.mid, lv.high):               # every level held inside the amplifier
        assert -13.5 <= lv.u_at(level) <= 13.5


def test_levels_centred_when_neither_fits_and_refused_when_nothing_does():
    # K = 0.6, u0 = 10, y0 = -1: the amplifier holds y only up to -7 + 0.6 x 12 = 0.2
    lv = pid.chapter2_levels(0.6, 10.0, -1.0)
    assert lv.moved and "centred" in lv.why
    assert -8.0 <= lv.low and lv.high <= 0.2 + 1e-9 and lv.high - lv.low == pytest.approx(2.0)
    with pytest.raises(DesignError, match="do not fit"):
        pid.chapter2_levels(1.2592, 2.0, 30.0)            # a board the ADC cannot read at all


def test_targets_on_shifted_levels_are_the_targets_of_the_unshifted_board():
    """A board with rest output b is the board without it, levels shifted by b: the PI
    targets agree, and r_big is reported in the board's units."""
    lv = pid.chapter2_levels(0.7, 5.0, 0.0)
    tg = pi_targets.chapter2_targets_on(lv, 0.3, 0.5912, 10.0, 2.0, 4.0)
    from labkit.design.pi_targets import chapter2_targets
    ref = chapter2_targets(0.7, 0.3, 0.5912, 10.0, 2.0, 4.0 - lv.rest, r0=lv.low - lv.rest,
                           r1=lv.high - lv.rest, start=0.0)
    assert tg.wn.used == ref.wn.used and tg.ts.used == ref.ts.used
    assert tg.r_big.asked == 4.0 and tg.r_big.used == pytest.approx(ref.r_big.used + lv.rest)


# ---- the chapter on offset boards -------------------------------------------------------

def _out(nb, cell_id) -> str:
    cell = next(c for c in nb.cells if c.get("id") == cell_id)
    return "".join(o.get("text", "") for o in cell.outputs if o.get("output_type") == "stream")


@pytest.mark.parametrize("K, u0, y0, kept", [(1.2592, 1.0, 6.0, True), (0.7, 5.0, 0.0, False)],
                         ids=["y0-6-levels-kept", "K0.7-rest-minus3.5-levels-moved"])
def test_chapter2_runs_on_a_board_with_an_offset(tmp_path, K, u0, y0, kept):
    pytest.importorskip("papermill")
    board = _board(tmp_path, "offset", K, 0.21, u0, y0)
    out = tmp_path / "ch02.ipynb"
    outcome = boardzoo.run_chapter("02", board, out)
    assert outcome.status == "completed", outcome.error
    nb = nbformat.read(str(out), as_version=4)
    lv = pid.chapter2_levels(K, u0, y0)
    assert lv.moved is (not kept)
    text = _out(nb, "4c73c899")
    assert f"levels of the step: {lv.low:g} -> {lv.high:g} V" in text
    assert ("the handout's levels, kept" in text) is kept
    # the bumpless start holds the middle level with the board's own input u0 + (Y - y0)/K
    assert f"u0 = {lv.u_at(lv.mid):.3f} V when the loop takes over" in _out(nb, "2a04b1dd")
    assert f"max |u - u0| < 1e-9" in _out(nb, "2a04b1dd")
    # the device run (bench with the board's rest output) agrees with the design in absolute units
    dev = _out(nb, "b753224e")
    assert "measured vs design" in dev and f"{lv.low:g} -> {lv.high:g} V step" in dev
    assert "loop simulation vs python-control closed loop: max |dy| < 1e-9" in _out(nb, "1da2cf06")
