"""Chapter 2b on the student's own heater: ``labkit.virtual.thermal.unit_of_data`` gives the
unit whose step test is in the data folder in use, and sections 3-5 of the notebook simulate
that unit (not the handout's nominal ``ThermalPlant()``) under ``LABKIT_DATA``."""

from __future__ import annotations

import json

import nbformat
import pytest

from labkit import datagen
from labkit.virtual import spread
from labkit.virtual.thermal import ThermalBenchError, ThermalPlant, unit, unit_of_data

SEED = 4242          # another student's unit (not the shipped DEFAULT_SEED)


@pytest.fixture(scope="module")
def student_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("student4242") / "data"
    datagen.regenerate(out, SEED, names=["thermal"])
    return out


def test_the_shipped_data_is_the_handouts_bench():
    p = unit_of_data()
    nominal = ThermalPlant()
    assert (p.k, p.tau, p.delay, p.seed) == (nominal.k, nominal.tau, nominal.delay,
                                             spread.DEFAULT_SEED)


def test_a_regenerated_folder_gives_its_seeds_unit(student_data, monkeypatch):
    f = spread.factors(SEED, ("k", "tau", "delay"), "thermal")      # the spread, read directly
    nominal = ThermalPlant()
    p = unit_of_data(student_data / "thermal" / "step.csv")
    assert p.seed == SEED
    assert p.k == pytest.approx(nominal.k * f["k"], rel=1e-12)
    assert p.tau == pytest.approx(nominal.tau * f["tau"], rel=1e-12)
    assert p.delay == pytest.approx(nominal.delay * f["delay"], rel=1e-12)
    assert abs(p.k / nominal.k - 1) >= spread.LOW - 1e-9            # another unit indeed
    monkeypatch.setenv("LABKIT_DATA", str(student_data))            # the folder in use
    assert unit_of_data().k == p.k and unit(SEED).tau == p.tau


def test_records_that_are_not_the_benchs_are_refused(student_data, tmp_path):
    src = (student_data / "thermal" / "step.csv").read_text().splitlines()
    meta_line = next(i for i, line in enumerate(src) if line.startswith("# meta:"))
    meta = json.loads(src[meta_line][len("# meta:"):])
    meta["plant"]["k"] = 5.0                                        # edited by hand
    edited = src.copy()
    edited[meta_line] = "# meta: " + json.dumps(meta)
    bad = tmp_path / "edited.csv"
    bad.write_text("\n".join(edited) + "\n")
    with pytest.raises(ThermalBenchError, match="edited.csv.*k = 5"):
        unit_of_data(bad)
    plain = tmp_path / "plain.csv"                                  # a capture without meta
    plain.write_text("t,u,y\n" + "".join(f"{i}.0,0.0,25.0\n" for i in range(5)))
    with pytest.raises(ThermalBenchError, match="plain.csv.*not a step test of the virtual"):
        unit_of_data(plain)


def _stream(nb, cell_id) -> str:
    cell = next(c for c in nb.cells if c.get("id") == cell_id)
    return "".join(o.get("text", "") for o in cell.outputs if o.get("output_type") == "stream")


def test_chapter2b_sections_3_to_5_run_on_the_students_unit(student_data, tmp_path, monkeypatch):
    pm = pytest.importorskip("papermill")
    from labkit.io.paths import PROJECT_ROOT

    monkeypatch.setenv("LABKIT_DATA", str(student_data))
    out = tmp_path / "02b.ipynb"
    pm.execute_notebook(str(PROJECT_ROOT / "notebooks" / "02b_thermal_adaptive.ipynb"), str(out),
                        kernel_name="python3", progress_bar=False, log_output=False,
                        cwd=str(tmp_path), execution_timeout=600)
    nb = nbformat.read(str(out), as_version=4)
    p, nominal = unit(SEED), ThermalPlant()
    assert f"k = {p.k:.3g}" != f"k = {nominal.k:.3g}"               # the check can tell them apart
    assert f"your unit (seed {SEED} of the data folder in use): k = {p.k:.3g}, tau = {p.tau:.3g}" \
        in _stream(nb, "215b6ff8")
    # section 4 (RMRAC) and section 5 (the device run and its design) on that unit
    assert f"your unit (k = {p.k:.3g} degC/V" in _stream(nb, "a59c80db")
    sec5 = _stream(nb, "c31969b5")
    assert f"your unit: k = {p.k:.3g} degC/V, tau = {p.tau:.3g} s, delay = {p.delay:.3g} s" in sec5
    from labkit.design import pid
    dk = pid.pi_matching(p.k, p.tau, 3.5, 0.02, target="eq4")
    assert f"kp = {dk.Kp:.4f} V/degC, Ti = {dk.Ti:.2f} s" in sec5
    # section 3: the seed's C PI on the unit (its overshoot differs from the nominal bench's)
    from labkit import thermal
    cap = thermal.run_pi_on_bench(thermal.Seed003PI.as_written(r=32.0), plant=unit(SEED),
                                  duration=2400)
    assert f"at 32 degC both overshoot ({thermal.overshoot(cap):.1f} %" in _stream(nb, "304a7b30")
