"""``gyrocal montecarlo``'s bound with the unmeasured sea (CRBsea), against a hand derivation
from the simulator's parameters and the white-noise bound it must reduce to.

The density itself is checked against the simulated platform in test_sea_floor.py; here the
bound is checked where its propagation to an angle is one coupling: m_xz is gyro x's coupling
under azimuth dither (psi 0), so its bound is that coupling's, whose noise is the white ARW plus
the residual pitch rate gyro x senses at psi 0.
"""
from __future__ import annotations

import json
import math

import pytest

from gyrocal.cli import main
from gyrocal.cli.montecarlo import angle_crb, coupling_crb, sea_coupling_crb
from gyrocal.sim import simulate
from gyrocal.sim.scenarios import scenario_params
from gyrocal.sim.sea_models import swell_spectrum


def test_swell_bound_of_an_azimuth_angle_by_hand():
    s = simulate("swell", seed=0, duration_s=60)
    p = scenario_params("swell")
    f0 = 1.0 / p.dither_period_s
    deg = math.pi / 180.0
    # gyro x at psi 0 senses the residual pitch: isolation * pitch angle, its rate at f0
    s_tilt = (p.isolation * p.swell_pitch_rms_deg * deg * 2 * math.pi * f0) ** 2 \
        * float(swell_spectrum(p)(f0))
    white = 2.0 * s.truth.arw_rad_rts ** 2
    want = angle_crb(s)["xz"] * math.sqrt(1.0 + s_tilt / white)
    sea = angle_crb(s, sea_coupling_crb(s))
    assert sea["xz"] == pytest.approx(want, rel=1e-9)
    # the vertical gyro's angles carry the heading, far above the tilt
    assert sea["zx"] > 100.0 * sea["xz"]


@pytest.mark.parametrize("scenario", ["sea_lines", "paper2003"])
def test_bound_is_the_white_one_where_the_sea_is_lines(scenario):
    s = simulate(scenario, seed=0, duration_s=60)
    sea = sea_coupling_crb(s)
    for sd, white in zip(sea, coupling_crb(s)):
        assert list(sd) == pytest.approx([white] * 3, rel=1e-12)


def _mc(capsys, tmp_path, scenario):
    out = tmp_path / f"{scenario}.json"
    code = main(["montecarlo", "--scenario", scenario, "--runs", "1", "--duration", "60",
                 "--method", "ls", "--no-progress", "-o", str(out)])
    stdout, _ = capsys.readouterr()
    return code, stdout, json.loads(out.read_text())


def test_table_shows_the_sea_bound_only_where_it_differs(capsys, tmp_path):
    code, stdout, doc = _mc(capsys, tmp_path, "swell")
    assert code == 0
    assert "CRBsea" in stdout and "RMS/CRBsea" in stdout
    rows = {r["angle"]: r for r in doc["rows"]}
    assert rows["m_xz"]["crb_sea_arcsec"] == pytest.approx(doc["crb_sea_arcsec"]["xz"])
    assert rows["m_xz"]["crb_sea_arcsec"] > 10.0 * rows["m_xz"]["crb_arcsec"]
    assert rows["m_xz"]["rms_over_crb_sea"] == pytest.approx(
        rows["m_xz"]["rms_arcsec"] / rows["m_xz"]["crb_sea_arcsec"])
    code, stdout, doc = _mc(capsys, tmp_path, "lab")
    assert code == 0
    assert "CRBsea" not in stdout
    for r in doc["rows"]:
        assert r["crb_sea_arcsec"] == r["crb_arcsec"]
