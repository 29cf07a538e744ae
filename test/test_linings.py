"""Lining library (config/linings.yaml, clutch_twin.physics.linings)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from clutch_twin.physics.linings import (LINING_CODES, LiningError, fit_factor, load_linings)

REPO = Path(__file__).resolve().parents[1]
LIB = REPO / "config" / "linings.yaml"

# PHYSICS 3.4 lining table, as printed
E_GPA = [10.40, 15.10, 11.40, 4.89, 6.80, 11.30, 10.80, 4.92, 4.58, 5.29, 8.83, 9.49, 7.04,
         6.76, 5.16, 5.24, 4.21, 5.35]
DELTA = [106, 179, 164, 94, 93, 110, 91, 78, 119, 90, 98, 164, 90, 111, 117, 140, 128, 115]
LAM = [16.56, 17.77, 19.57, 21.83, 13.36, 11.10, 7.92, 12.54, 13.60, 25.70, 11.08, 23.01, 9.42,
       16.59, 11.06, 19.70, 30.78, 18.30]
PRESSURE = [50, 80, 110, 50, 80, 110, 80, 110, 50, 110, 50, 80, 80, 110, 50, 110, 50, 80]


@pytest.fixture(scope="module")
def lib():
    return load_linings(LIB)


def test_library_has_the_18_codes_with_the_printed_values(lib) -> None:
    assert lib.codes() == list(LINING_CODES)
    for i, code in enumerate(LINING_CODES):
        lin = lib[code]
        assert lin.E == pytest.approx(E_GPA[i] * 1e9)
        assert lin.delta == pytest.approx(DELTA[i] * 1e-9)       # printed "um" read as nm
        assert lin.lam == pytest.approx(LAM[i] * 1e-3)           # printed "um" read as mm
        assert lin.moulding_pressure == PRESSURE[i]
        assert lin.cu == [0, 3, 6][(i % 9) // 3] and lin.mc == [3, 6, 9][i % 3]


def test_scaling_gives_pressure_undulation_near_one_and_vc_inside_the_sliding_range(lib) -> None:
    p = 1.6e5                                    # mean shoe pressure at 1600 r/min, mu 0.28 [Pa]
    pn = np.array([lib.isothermal_undulation(c, p) for c in lib.codes()])
    assert 0.3 < pn.min() and pn.max() < 3.5
    vc = np.array([lib.critical_velocity(c, 0.3) for c in lib.codes()])
    assert 0.1 < vc.min() and vc.max() < 1.1      # m/s; the cycle slides from ~11 m/s to 0


def test_slopes_are_negative_and_the_three_most_judder_prone_average_minus_005(lib) -> None:
    slopes = np.array([lib[c].slope for c in lib.codes()])
    assert np.all(slopes < 0.0) and slopes.mean() < 0.0
    assert np.sort(slopes)[:3].mean() == pytest.approx(-0.05, abs=5e-4)


def test_slopes_follow_the_documented_rule_e_delta_over_lam(lib) -> None:
    score = np.array(E_GPA) * np.array(DELTA) / np.array(LAM)
    rule = -0.05 * score / np.sort(score)[-3:].mean()
    slopes = np.array([lib[c].slope for c in lib.codes()])
    np.testing.assert_allclose(slopes, rule, atol=6e-5)


def test_straight_line_fit_of_the_law_over_the_window_recovers_the_slope(lib) -> None:
    for code in (2, 10, 17):
        law = lib[code].friction_law()
        v = np.linspace(0.0, law.fit_velocity, 2001)
        slope = np.polyfit(v, law.mu_v(v), 1)[0]
        assert slope == pytest.approx(lib[code].slope, rel=1e-3)
        # slip speed [rad/s] and sliding velocity [m/s] agree through the drum radius
        assert law.mu(0.5 / 0.065) == pytest.approx(float(law.mu_v(0.5)), rel=1e-12)


def test_fit_factor_matches_its_closed_form_at_one_decay_length() -> None:
    assert fit_factor(1.0, 1.0) == pytest.approx(-12.0 * (0.5 - 1.5 / math.e), rel=1e-12)


def test_slope_steepens_as_the_lining_heats(lib) -> None:
    law = lib[7].friction_law()
    assert law.effective_slope(126.0) < law.effective_slope(26.0) == pytest.approx(lib[7].slope)


def test_heat_partition_and_distortivity_follow_the_effusivity_split(lib) -> None:
    e_m = math.sqrt(8.5 * 2300.0 * 130.6)
    e_d = math.sqrt(60.2 * 7872.0 * 481.0)
    rw = e_m / (e_m + e_d)
    assert lib.heat_partition(1) == pytest.approx(rw, rel=1e-12)
    c_m, c_d = 3e-5 * 1.3 / 8.5, 1.2e-5 * 1.3 / 60.2
    assert lib.distortivity(1) == pytest.approx(rw * c_m + (1 - rw) * c_d, rel=1e-12)
    e_r = 1.0 / (0.91 / 10.4e9 + 0.91 / 200e9)
    assert lib.reduced_modulus(1) == pytest.approx(e_r, rel=1e-12)
    assert lib.critical_velocity(1, 0.3) == pytest.approx(
        4 * math.pi / (lib.distortivity(1) * 0.3 * e_r * 16.56e-3), rel=1e-12)


def _edit(tmp_path: Path, change) -> Path:
    doc = yaml.safe_load(LIB.read_text())
    change(doc)
    out = tmp_path / "linings.yaml"
    out.write_text(yaml.safe_dump(doc))
    return out


@pytest.mark.parametrize("change,match", [
    (lambda d: d["linings"][3].pop("E"), r"linings\.3\.E: missing"),
    (lambda d: d["linings"][5].update(slope=0.02), r"linings\.5\.slope: must be <= 0"),
    (lambda d: d["linings"][2].update(lam="wide"), r"linings\.2\.lam: must be a finite number"),
    (lambda d: d["linings"][4].update(colour=1), r"linings\.4\.colour: unknown key"),
    (lambda d: d["friction"].update(decay_velocity=0.0), r"friction\.decay_velocity: must be > 0"),
    (lambda d: d["materials"]["drum"].update(poisson=0.7), r"materials\.drum\.poisson"),
    (lambda d: d.pop("scales"), r"\(top level\)\.scales: missing"),
])
def test_bad_library_names_file_and_key(tmp_path: Path, change, match: str) -> None:
    path = _edit(tmp_path, change)
    with pytest.raises(LiningError, match=match) as info:
        load_linings(path)
    assert str(path) in str(info.value)


def test_unknown_code_and_missing_file_are_clear(lib, tmp_path: Path) -> None:
    with pytest.raises(LiningError, match=r"linings\.19: no such lining"):
        lib[19]
    with pytest.raises(LiningError, match="cannot read lining library"):
        load_linings(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("linings: [1, 2\n")
    with pytest.raises(LiningError, match="not valid YAML"):
        load_linings(bad)
