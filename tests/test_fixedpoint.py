"""labkit.fixedpoint: the Q15 path (scaling, bit-exact reference of firmware/core/lk_q15.c on
the host and on the AVR in simavr, the coefficient-quantisation check)."""

import math
import shutil
import subprocess
from pathlib import Path

import control
import numpy as np
import pytest
from needs import need_tools

from labkit import LabkitError
from labkit.boards import ARDUINO_UNO, F28335
from labkit.controllers import PID, SOS, from_vector, run
import labkit.fixedpoint as fp

FW = fp.FIRMWARE
TS = 1e-3
#: seed 001, example 4.1: the motor 1.2592 / (0.21 s + 1), sampled at 1 ms
PLANT = control.c2d(control.tf([1.2592], [0.21, 1.0]), TS)
KP, KI = 0.3335, 0.000794047606   # the PI of seed 001 3.2.2 (kp, ki = Kp h / (2 Ti))
PWM_LSB = (ARDUINO_UNO.u_max - ARDUINO_UNO.u_min) / (2 ** ARDUINO_UNO.pwm_bits - 1)


def pi_as_one_section():
    """The same PI written as one direct-form section C(z) = (b0 + b1 z^-1) / (1 - z^-1):
    b0 and b1 almost cancel (the zero at 0.9952 sits next to the integrator's pole)."""
    return SOS(1.0, [[KP + KI, -(KP - KI), 0.0, -1.0, 0.0]], 0.0, 5.0)


# ------------------------------------------------------------------ primitives
def test_rshr_rounds_half_up_like_the_formula():
    rng = np.random.default_rng(1)
    for a in [*rng.integers(-2 ** 31, 2 ** 31 - 2 ** 16, 300), -3, 3, -5, 5, -1, 1, 0]:
        for f in (1, 2, 7, 8, 9, 15, 16, 17, 24, 30):
            assert fp.rshr(int(a), f) == math.floor((int(a) + 2 ** (f - 1)) / 2 ** f)
    assert fp.rshr(12345, 0) == 12345


def test_saturation_and_q31():
    assert fp.sat16(40000) == 32767 and fp.sat16(-40000) == -32768 and fp.sat16(-7) == -7
    assert fp.add32(2 ** 31 - 1, 1) == 2 ** 31 - 1 and fp.add32(-2 ** 31, -1) == -2 ** 31
    assert fp.q31(2 ** 29, 15) == 2 ** 30          # 0.5 with 30 fractional bits -> Q31
    assert fp.q31(2 ** 30, 14) == 2 ** 31 - 1      # 2.0 saturates
    assert fp.q31(3, 17) == 2                      # right shift by one, rounded up


def test_converters_of_the_dispatcher():
    # 10-bit ADC on the Y = 5 V scale: code 512 is 2.5 V, Q15 0.5
    assert fp.from_code(512, 10) == 2 ** 14
    assert fp.from_q15(fp.from_code(1023, 10), 5.0) == pytest.approx(1023 * 5.0 / 1024)
    # PWM of 8 bits (top 255) on U = 5 V: u = 2.5 V -> 128 (127.5 rounded up), u < 0 -> 0
    assert fp.to_duty(2 ** 14, 255) == 128 and fp.to_duty(-5, 255) == 0
    assert fp.to_duty(32767, 255) == 255
    assert fp.to_mv(2 ** 14, 5000) == 2500 and fp.to_mv(-2 ** 14, 5000) == -2500


# ------------------------------------------------------------------ scaling
@pytest.mark.parametrize("name,ctype,vec", fp.BENCH_VECTORS, ids=[b[0] for b in fp.BENCH_VECTORS])
def test_every_sum_obeys_the_l1_rule(name, ctype, vec):
    d = fp.to_fixed(from_vector(ctype, vec), ARDUINO_UNO)
    c = fp.FixedController(ctype, d.words)
    if ctype == "SOS":
        groups = [g for s in c.sec for g in ((s[:3], s[3]), (s[4:6], s[6]))]
    elif ctype == "RST":
        groups = [(c.R, c.fr), (c.S, c.fs), (c.T, c.ft)]
    elif ctype == "SS":
        groups = [*c.rows, (c.K, c.fk)]
    else:
        groups = []
    for coefs, f in groups:
        assert 2 <= f <= 30
        assert max(abs(q) for q in coefs) <= 2 ** 15 - 1
        # with |x| <= 2^15 every partial sum stays inside int32
        assert sum(abs(q) for q in coefs) * 2 ** 15 < 2 ** 31
    assert all(-2 ** 15 <= w < 2 ** 15 for w in d.words)


def test_observer_state_scaling_follows_the_l1_norms():
    ss4 = dict((b[0], b) for b in fp.BENCH_VECTORS)["ss4_max"]
    d = fp.to_fixed(from_vector("SS", ss4[2]), ARDUINO_UNO)
    peak, k = np.array(d.scaling["peak_volts"]), np.array(d.scaling["k"])
    Y = ARDUINO_UNO.adc_max
    # each state's full scale Y 2^k covers its worst-case peak, with less than a factor 2 spare
    assert np.all(peak <= Y * 2.0 ** k) and np.all(peak > Y * 2.0 ** (k - 1))
    # the small states of this observer get more resolution than the input full scale
    assert k.min() < 0


def test_l1_norm_of_a_first_order_response():
    # x(k+1) = 0.5 x + w: impulse response 1, 0.5, 0.25, ... sums to 2
    assert fp._l1([[0.5]], [1.0])[0] == pytest.approx(2.0)
    assert math.isinf(fp._l1([[1.0]], [1.0])[0])
    assert fp._tf_l1(np.array([1.0]), np.array([1.0, -0.5])) == pytest.approx(2.0)


def test_dequantised_coefficients_are_close_to_the_design():
    pid = from_vector("PID", dict((b[0], b) for b in fp.BENCH_VECTORS)["pid"][2])
    c = fp.quantised_coefficients(pid)
    for k in ("kp", "ki", "ad", "bd"):
        exact = float(getattr(pid, k))
        assert c[k] == pytest.approx(exact, rel=2.0 ** -13)


def test_bad_arguments_are_labkit_errors():
    pid = PID(KP, KI, 0, 0, 0, 0, 5, 1)
    with pytest.raises(fp.FixedPointError, match="PID, SOS, RST or SS"):
        fp.to_fixed(object())
    with pytest.raises(fp.FixedPointError, match="bits"):
        fp.to_fixed(pid, bits=20)
    with pytest.raises(fp.FixedPointError, match="BoardSpec"):
        fp.to_fixed(pid, board="uno")
    with pytest.raises(fp.FixedPointError, match="too large"):
        fp.to_fixed(PID(1e6, 0, 0, 0, 0, 0, 5, 0))
    with pytest.raises(fp.FixedPointError, match="discrete"):
        fp.check_quantisation(pid, control.tf([1], [1, 1]))
    assert issubclass(fp.QuantisationError, LabkitError)
    assert issubclass(fp.FixedPointError, ValueError)


def test_other_board_changes_the_scaling():
    pid = PID(KP, KI, 0, 0, 0, 0, 3.0, 1)
    uno, f28 = fp.to_fixed(pid, ARDUINO_UNO), fp.to_fixed(pid, F28335)
    assert (uno.y_scale, uno.u_scale) == (5.0, 5.0)
    assert (f28.y_scale, f28.u_scale) == (3.0, 3.3)
    assert uno.words != f28.words


# ------------------------------------------------------------------ the reference
def test_fixed_point_follows_the_float_controllers():
    """Over the golden sequences the Q15 output stays within about one PWM step of the float32
    controller (rst8_max is left out: its bang-bang test vector flips on any difference)."""
    for name, d, fvec, rq, yq, uq, _ in fp.golden_cases():
        if name == "rst8_max":
            continue
        r, y = [fp.from_q15(x, d.y_scale) for x in rq], [fp.from_q15(x, d.y_scale) for x in yq]
        uf = run(from_vector(d.ctype, fvec), r, y)
        uq_volts = d.run(r, y)
        assert np.array_equal(uq_volts, [fp.from_q15(u, d.u_scale) for u in uq])
        err = np.max(np.abs(uf - uq_volts))
        assert err < 1.5 * PWM_LSB, name


def test_golden_header_is_current():
    assert fp.GOLDEN_HEADER.read_text() == fp.golden_header_text(), \
        "firmware/tests/q15_golden.h is stale: run labkit.fixedpoint.write_golden_header()"


def test_fixed_header_declares_the_vector():
    d = fp.to_fixed(PID(KP, KI, 0.6, 2.668, 0, 0, 5, 1))
    h = fp.fixed_header(d)
    assert "#define LK_Q15_TYPE 1" in h and f"LK_Q15_NPARAMS {len(d.words)}" in h
    assert "{" + ", ".join(map(str, d.words)) + "}" in h
    with pytest.raises(fp.FixedPointError):
        fp.fixed_header(fp.to_fixed(PID(KP, KI, 0, 0, 0, 0, 5, 1), bits=8))


def test_export_header_checks_then_declares(tmp_path):
    pid = PID(KP, KI, 0, 0, 0, 0, 5, 1)
    h = fp.export_header(pid, PLANT)
    assert "every closed-loop pole stays within" in h and "#define LK_Q15_TYPE 1" in h
    with pytest.raises(fp.QuantisationError, match="refused for 16-bit"):
        # poles so close to z = 1 that 16 bits are not enough: the PI as one section at 5 us
        plant = control.c2d(control.tf([1.2592], [0.21, 1.0]), 5e-6)
        ki = KP * 5e-6 / (2 * 0.21)
        fp.export_header(SOS(1.0, [[KP + ki, -(KP - ki), 0, -1, 0]], 0, 5), plant)
    # the header compiles with lk_q15.c and the vector it declares is accepted
    src = tmp_path / "use.c"
    src.write_text('#include <stdio.h>\n#include "lk_ctrl.h"\n#include "lk_q15.h"\n' + h +
                   "int main(void) { lk_q15 c; return lk_q15_init(&c, LK_Q15_TYPE, "
                   "LK_Q15_PARAMS, LK_Q15_NPARAMS) != LK_COEF_OK; }\n")
    if shutil.which("gcc"):
        exe = tmp_path / "use"
        subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", f"-I{FW / 'core'}", str(src),
                        str(FW / "core" / "lk_q15.c"), "-o", str(exe)], check=True)
        assert subprocess.run([str(exe)]).returncode == 0


def test_c_core_matches_the_reference_on_the_host(tmp_path):
    need_tools("gcc")
    exe = tmp_path / "test_q15"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off",
                    "-O2", str(FW / "tests" / "test_q15.c"), str(FW / "core" / "lk_q15.c"),
                    str(FW / "core" / "lk_ctrl.c"),
                    "-o", str(exe)], check=True)
    out = subprocess.run([str(exe)], capture_output=True, text=True).stdout
    assert out.rstrip().endswith(" 0 failed"), out
    assert out.count("bit-exact: yes") == len(fp.BENCH_VECTORS + fp.GOLDEN_EXTRA)


def test_avr_bit_exact_and_fast():
    need_tools("gcc", "avr-gcc", "avr-nm", "simavr")
    res = fp.avr_bench()
    # Q15 and float32 steps both bit-exact with their Python references, on the AVR
    cases = fp.BENCH_VECTORS + fp.GOLDEN_EXTRA
    assert res["golden_ok"] == {**{b[0]: True for b in cases},
                                **{b[0] + "_float": True for b in cases}, "mac": True,
                                "rshr": True}
    cyc = res["cycles"]
    assert cyc["pid_q15"] <= 1000
    assert cyc["rst8_max_q15"] <= 4000 and cyc["ss4_max_q15"] <= 4000
    # fixed point is the faster path on the AVR for every controller
    for name, _, _ in fp.BENCH_VECTORS:
        assert cyc[f"{name}_q15"] < cyc[name] / 2, name
    # the rows labkit bench can report, under the names of issue 13
    rows = {r["name"]: r["value"] for r in fp.bench_metrics(res)}
    assert rows["avr_cycles_pid_q15"] == cyc["pid_q15"]
    assert rows["avr_cycles_rst8_q15_max"] == cyc["rst8_max_q15"]
    assert {"avr_cycles_sos2_q15", "avr_cycles_ss4_q15_max", "avr_ctrl_cycles_pid",
            "avr_cycles_frame_encode"} <= set(rows)


# ------------------------------------------------------------------ quantisation check
def test_quantisation_refuses_at_8_bits_and_passes_at_16():
    c = pi_as_one_section()
    with pytest.raises(fp.QuantisationError) as exc:
        fp.check_quantisation(c, PLANT, bits=8)
    msg = str(exc.value)
    assert "8-bit" in msg and "unit circle" in msg and "refused" in msg
    rep = exc.value.report
    assert not rep.ok and rep.bits == 8
    assert np.any(np.abs(rep.poles_quantised) >= 1.0) or np.any(rep.moves > rep.allowed)
    ok = fp.check_quantisation(c, PLANT, bits=16)
    assert ok.ok and np.all(ok.moves <= ok.allowed) and np.all(np.abs(ok.poles_quantised) < 1)
    assert "16-bit" in ok.message


def test_separate_gains_survive_fewer_bits_than_the_direct_form():
    """The PID keeps one exponent per gain: the same PI that fails as one direct-form section
    at 8 bits passes as a PID (the lesson of seed 002: the realisation matters)."""
    pid = PID(KP, KI, 0, 0, 0, 0, 5, 1)
    assert fp.check_quantisation(pid, PLANT, bits=8).ok
    with pytest.raises(fp.QuantisationError):
        fp.check_quantisation(pi_as_one_section(), PLANT, bits=8)


def test_observer_with_a_repeated_pole_needs_more_than_8_bits():
    """ss4_max: observer eigenvalues 0.8 (twice), 0.7, 0.6; the plant is its own model."""
    v = dict((b[0], b) for b in fp.BENCH_VECTORS)["ss4_max"][2]
    ctrl = from_vector("SS", v)
    plant = control.ss(np.reshape(v[1:17], (4, 4)), np.reshape(v[17:21], (4, 1)),
                       np.reshape(v[21:25], (1, 4)), 0, TS)
    with pytest.raises(fp.QuantisationError, match="repeated"):
        fp.check_quantisation(ctrl, plant, bits=8)
    assert fp.check_quantisation(ctrl, plant, bits=16).ok


def test_closed_loop_poles_match_python_control():
    pid = PID(KP, KI, 0, 0, 0, 0, 5, 1)
    p = np.sort_complex(fp.closed_loop_poles("PID", fp._source(pid)[1], PLANT))
    # C(z) of eq. 3.19 without derivative: kp + ki (1 + z^-1) / (1 - z^-1)
    C = control.tf([KP + KI, -(KP - KI)], [1, -1], TS)
    ref = control.feedback(C * PLANT, 1).poles()
    for z in ref:  # every pole of the minimal loop appears (the extra state sits at z = 0)
        assert np.min(np.abs(p - z)) < 1e-9
    assert np.sum(np.abs(p) < 1e-9) == p.size - ref.size


def test_unstable_design_is_reported_as_such():
    with pytest.raises(fp.FixedPointError, match="unstable"):
        fp.check_quantisation(PID(-5.0, 0.0, 0, 0, 0, -5, 5, 0), PLANT)
