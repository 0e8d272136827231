"""Calibration.report() shows the coupling priors each experiment's estimator was given: the
plan bounds in the units of the CLI options that set them (arcsec, ppm), "priors off" when
they were 0, "none" for the paper method, and priors of another form as recorded."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gyrocal._prior_report import plan_bounds
from gyrocal.calibration import Calibration, calibrate, plan_coupling_prior
from gyrocal.cli import main
from gyrocal.sim import simulate, write_session

ARCSEC = math.pi / 648000.0
NAMES = ("east", "north", "azimuth")


@pytest.fixture(scope="module")
def manifest(tmp_path_factory):
    d = tmp_path_factory.mktemp("report_priors")
    write_session(simulate("paper2003", seed=4, duration_s=120), d)
    return d / "session.json"


def _prior_lines(report: str) -> dict:
    """Experiment name -> the report line right after that experiment's line."""
    lines = report.splitlines()
    out = {}
    for i, line in enumerate(lines):
        words = line.split()
        if words and words[0] in NAMES and " axis " in line:
            out[words[0]] = lines[i + 1].strip() if i + 1 < len(lines) else ""
    return out


@pytest.mark.parametrize("argv, expected", [
    (["--prior-misalignment-arcsec", "412.5", "--prior-scale-factor-ppm", "250"],
     "priors (1-sigma) misalignment 412.5 arcsec, scale factor 250 ppm"),
    ([], "priors (1-sigma) misalignment 206.3 arcsec, scale factor 1000 ppm"),  # 1e-3 rad, 1e-3
    (["--prior-misalignment-arcsec", "0", "--prior-scale-factor-ppm", "0"], "priors off"),
    (["--prior-misalignment-arcsec", "0", "--prior-scale-factor-ppm", "30"],
     "priors (1-sigma) misalignment off, scale factor 30 ppm"),
], ids=["given", "default", "off", "scale-only"])
def test_cli_report_shows_the_priors_the_options_set(manifest, tmp_path, capsys, argv, expected):
    out = tmp_path / "cal.json"
    assert main(["calibrate", str(manifest), "-o", str(out), *argv]) == 0
    printed = capsys.readouterr().out
    assert _prior_lines(printed) == {n: expected for n in NAMES}
    # the file keeps what the report says: load it back and report again
    assert _prior_lines(Calibration.load(out).report()) == {n: expected for n in NAMES}


def test_paper_method_reports_no_priors():
    cal = calibrate(simulate("paper2003", seed=2, duration_s=500), method="paper")
    assert set(_prior_lines(cal.report()).values()) == {"priors none (method paper uses none)"}


def test_hand_given_priors_are_reported_as_recorded(manifest):
    cal = calibrate(manifest, estimator_options={"coupling_prior": [0.5, 0.5, 0.0],
                                                 "coupling_prior_std": [0.1, 0.25, 0.0]})
    assert set(_prior_lines(cal.report()).values()) == {
        "priors (coupling, 1-sigma) gx 0.5 +- 0.1, gy 0.5 +- 0.25, gz none"}


def test_plan_bounds_invert_the_plans_priors_off_axis():
    # any axis and lock angle calibrate() may meet, any bounds: the two numbers come back
    rng = np.random.default_rng(11)
    for _ in range(200):
        axis = rng.normal(size=3)
        bm, bk = 10 ** rng.uniform(-6, -2), 10 ** rng.uniform(-6, -2)
        mu, std = plan_coupling_prior(axis, rng.uniform(-180, 180), bm, bk)
        got = plan_bounds(mu, std)
        if got is None:  # only where the two bounds are not separable (see below)
            assert np.ptp(mu * mu) < 1e-2
            continue
        np.testing.assert_allclose(got, (bm, bk), rtol=1e-6)


def test_plan_bounds_refuse_what_two_bounds_cannot_give():
    # a body-diagonal dither (d_i^2 = 1/3 on every channel) only knows bm^2 2/3 + bk^2 / 3
    d = np.ones(3) / math.sqrt(3.0)
    assert plan_bounds(d, np.full(3, 1e-3)) is None
    # sigmas that no pair of bounds gives, and a nominal that is not a unit vector
    assert plan_bounds([1.0, 0.0, 0.0], [1e-3, 2e-3, 3e-3]) is None
    assert plan_bounds([0.5, 0.5, 0.0], [1e-3, 1e-3, 1e-3]) is None


def test_report_of_a_file_written_before_the_priors_says_off(manifest):
    doc = json.loads(calibrate(manifest).to_json())
    for e in doc["experiments"]:
        del e["coupling_prior"], e["coupling_prior_std"]
    assert set(_prior_lines(Calibration.from_dict(doc).report()).values()) == {"priors off"}
