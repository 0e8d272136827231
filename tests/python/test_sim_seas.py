"""The random seas of gyrocal.sim: scenarios ``sea_lines`` and ``swell`` (SPEC §8-9, issue 10).

Checked against the drawn parameters and against the spectrum formula of docs/simulator.md,
written out again here (not imported) so a slip in the simulator's formula shows."""
from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.signal import welch

import gyrocal.sim as sim
from gyrocal.sim import sea_models
from gyrocal.sim.ship_motion import ShipMotion
from gyrocal.sim.simulator import experiment_streams, sea_stream

DEG = np.pi / 180.0


def motion(scenario, seed, index=0, **overrides):
    """The ship motion the simulator draws for experiment ``index`` of ``seed``."""
    p = sim.scenario_params(scenario, overrides)
    return p, ShipMotion.from_params(p, experiment_streams(seed, index)[0], sea_stream(seed, index))


@pytest.mark.parametrize("scenario", ["sea_lines", "swell"])
def test_seas_reproducible_by_seed(scenario):
    a = sim.simulate(scenario, seed=5, duration_s=10.0)
    b = sim.simulate(scenario, seed=5, duration_s=10.0)
    longer = sim.simulate(scenario, seed=5, duration_s=30.0)   # same sea at any record length
    assert [e.sea for e in a.experiments] == [e.sea for e in longer.experiments]
    c = sim.simulate(scenario, seed=6, duration_s=10.0)
    for ea, eb, ec in zip(a.experiments, b.experiments, c.experiments):
        np.testing.assert_array_equal(ea.gyro, eb.gyro)
        assert ea.sea == eb.sea
        assert ea.sea != ec.sea and not np.array_equal(ea.gyro, ec.gyro)
    # each experiment draws its own sea
    assert a.experiments[0].sea != a.experiments[1].sea


def test_sea_lines_are_non_harmonic_distinct_and_in_range():
    f0 = 1.0 / 20.0
    record = 620.0      # the default record: settle 20 s + 600 s of dither
    n_lines = 0
    for seed in range(40):
        for index in range(3):
            p, m = motion("sea_lines", seed, index)
            lines = []
            for axis, (lo, hi) in (("heading", (3, 6)), ("pitch", (5, 15)), ("roll", (5, 15))):
                d = m.sea[axis]
                f = np.array(d["freq_hz"])
                assert f.size == 3
                assert np.all((1 / f >= 5.0) & (1 / f <= 30.0))
                assert lo <= sum(d["amp_deg"]) <= hi
                lines += list(f)
            # no line within 2 % of any k f0 / 2 (k = 1 .. 20 covers 5-30 s with room)
            k = np.arange(1, 21)[None, :] * (f0 / 2)
            lines = np.array(lines)
            assert np.all(np.abs(lines[:, None] - k) >= 0.02 * k), (seed, index, lines)
            gaps = np.abs(lines[:, None] - lines[None, :])[~np.eye(lines.size, dtype=bool)]
            assert gaps.min() > 1.0 / record
            n_lines += lines.size
            # the motion the simulator integrates is exactly the drawn lines
            np.testing.assert_allclose(m.heading.omega / (2 * np.pi), m.sea["heading"]["freq_hz"])
            np.testing.assert_allclose(m.pitch.amp, p.isolation * DEG * np.array(m.sea["pitch"]["amp_deg"]))
    assert n_lines == 40 * 3 * 9


def test_harmonic_guard_rule():
    f0 = 0.05
    assert sea_models.near_half_dither_harmonic(0.075 * 1.019, f0, 0.02)   # 1.9 % above 3 f0/2
    assert not sea_models.near_half_dither_harmonic(0.075 * 1.021, f0, 0.02)
    assert sea_models.near_half_dither_harmonic(0.05 * 0.985, f0, 0.02)     # just below f0
    assert not sea_models.near_half_dither_harmonic(0.0625, f0, 0.02)       # half-way
    # an impossible guard is an error naming the parameter, not an endless loop
    with pytest.raises(ValueError, match="sea_lines"):
        motion("sea_lines", 0, sea_period_min_s=9.9, sea_period_max_s=10.1, sea_lines_per_axis=5)


# ----------------------------------------------------------------------------- swell spectrum

def jonswap_two_peak(f, p):
    """docs/simulator.md: S^ = (1-a) J(f; Tp, gamma)/int J + a PM(f; T_long)/int PM."""
    def pm(f, fp):
        return f ** -5.0 * np.exp(-1.25 * (fp / f) ** 4)

    def js(f, fp, g):
        s = 0.07 if f <= fp else 0.09
        return pm(f, fp) * g ** np.exp(-(f - fp) ** 2 / (2 * s * s * fp * fp))

    fp, fl = 1 / p.swell_peak_period_s, 1 / p.swell_long_period_s
    lo, hi = p.swell_fmin_hz, p.swell_fmax_hz
    nj = quad(js, lo, hi, args=(fp, p.swell_gamma), points=[fp], limit=200)[0]
    npm = quad(pm, lo, hi, args=(fl,), points=[fl], limit=200)[0]
    a = p.swell_long_fraction
    return (1 - a) * js(f, fp, p.swell_gamma) / nj + a * pm(f, fl) / npm


def test_swell_shape_is_the_documented_formula_with_energy_at_the_dither_period():
    p = sim.scenario_params("swell")
    shape = sea_models.swell_spectrum(p)
    f = np.linspace(p.swell_fmin_hz, p.swell_fmax_hz, 97)
    np.testing.assert_allclose(shape(f), [jonswap_two_peak(x, p) for x in f], rtol=1e-9)
    assert quad(shape, p.swell_fmin_hz, p.swell_fmax_hz, points=[0.1, 1 / 18], limit=200)[0] \
        == pytest.approx(1.0, rel=1e-6)
    assert shape(np.array([0.01, 0.45])).tolist() == [0.0, 0.0]   # band-limited
    peak = shape(np.linspace(0.02, 0.4, 4001)).max()
    # real energy at the dither period (20 s) and at its second harmonic (10 s, the peak here)
    assert shape(0.05) > 0.1 * peak and shape(0.1) > 0.9 * peak


@pytest.mark.parametrize("axis,rms_key", [("pitch", "swell_pitch_rms_deg"),
                                          ("heading", "swell_heading_rms_deg")])
def test_swell_psd_matches_the_spectrum(axis, rms_key):
    """Welch PSD of the synthesised ship angle (isolation 1, so the angle is the ship's) in
    0.02 Hz bands over 0.03-0.25 Hz against sigma^2 times the band integral of the formula.
    With 4000 random-frequency components a band holds ~210 of them, so its power scatters by
    ~10 %: each band within 35 %, the mean over the 11 bands within 10 %."""
    p, m = motion("swell", 2, swell_components=4000, isolation=1.0)
    fs, T = 2.0, 16000.0
    t = np.arange(int(T * fs)) / fs
    x = getattr(m, axis)(t)[0]
    f, P = welch(x - x.mean(), fs=fs, nperseg=4096)
    sig2 = (getattr(p, rms_key) * DEG) ** 2
    ratios = []
    for a in np.arange(0.03, 0.25, 0.02):
        b = a + 0.02
        k = (f >= a) & (f < b)
        got = P[k].sum() * (f[1] - f[0])
        want = sig2 * quad(lambda v: jonswap_two_peak(v, p), a, b)[0]
        ratios.append(got / want)
    ratios = np.array(ratios)
    assert np.all(np.abs(ratios - 1) < 0.35), ratios
    assert abs(ratios.mean() - 1) < 0.10, ratios


def test_swell_carries_the_autopilot_line():
    p, m = motion("swell", 4)
    ap = m.sea["autopilot"]
    assert 120.0 <= ap["period_s"] <= 400.0 and 0.5 <= ap["amp_deg"] <= 2.0
    # least squares at the drawn frequency over whole periods of a long record recovers it
    # (the swell band starts at 0.02 Hz, far above 1/120 Hz)
    fa = 1.0 / ap["period_s"]
    t = np.arange(0.0, 10 * ap["period_s"], 0.5)
    h = m.heading(t)[0] - p.heading_deg * DEG
    A = np.column_stack([np.sin(2 * np.pi * fa * t), np.cos(2 * np.pi * fa * t), np.ones_like(t)])
    s, c, _ = np.linalg.lstsq(A, h, rcond=None)[0]
    assert np.hypot(s, c) / DEG == pytest.approx(ap["amp_deg"], rel=0.02)
    assert np.arctan2(c, s) == pytest.approx(np.angle(np.exp(1j * ap["phase_rad"])), abs=0.02)
    # and it is the strongest line of the heading's periodogram below 0.02 Hz
    F = np.fft.rfftfreq(t.size, 0.5)
    X = np.abs(np.fft.rfft(h - h.mean()))
    low = (F > 0) & (F < 0.02)
    assert abs(F[low][np.argmax(X[low])] - fa) <= 1.0 / t[-1]


# ----------------------------------------------------------------------------- declaring the sea

def test_manifest_declares_the_sea_only_when_asked(tmp_path):
    for scenario in ("paper2003", "moored", "sea_lines", "swell"):
        s = sim.simulate(scenario, seed=1, duration_s=10.0)
        m = json.loads(sim.write_session(s, tmp_path / scenario).read_text())
        assert all("disturbance_hz" not in e for e in m["experiments"])
        assert all(e.disturbance_hz == [] for e in s.experiments)
    # asked: sea_lines declares its strongest lines by platform rate (all three heading
    # lines here, as the tilt reaches the platform through the 1e-4 isolation) ...
    s = sim.simulate("sea_lines", seed=1, duration_s=10.0, overrides={"declare_sea": "true"})
    m = json.loads(sim.write_session(s, tmp_path / "declared").read_text())
    for e, entry in zip(s.experiments, m["experiments"]):
        heading = e.sea["heading"]["freq_hz"]
        tilt = e.sea["pitch"]["freq_hz"] + e.sea["roll"]["freq_hz"]
        assert entry["disturbance_hz"] == e.disturbance_hz == sorted(entry["disturbance_hz"])
        assert len(entry["disturbance_hz"]) == 4
        assert set(heading) < set(entry["disturbance_hz"]) < set(heading + tilt)
    # ... swell has no lines to declare
    s = sim.simulate("swell", seed=1, duration_s=10.0, overrides={"declare_sea": True})
    assert all(e.disturbance_hz == [] and e.sea["lines_hz"] == [] for e in s.experiments)
    tr = json.loads(sim.write_session(s, tmp_path / "sw", truth=True).with_name("truth.json").read_text())
    assert set(tr["sea"]) == {"east", "north", "azimuth"} and "autopilot" in tr["sea"]["east"]


def test_cli_simulate_seas_and_declare_flag(tmp_path, capsys):
    from gyrocal.cli import main

    assert main(["simulate", "--scenario", "swell", "-o", str(tmp_path / "s"), "--seed", "1",
                 "--duration", "5"]) == 0
    assert main(["simulate", "--scenario", "sea_lines", "-o", str(tmp_path / "d"), "--seed", "1",
                 "--duration", "5", "--set", "declare_sea=true"]) == 0
    plain = json.loads((tmp_path / "s" / "session.json").read_text())
    declared = json.loads((tmp_path / "d" / "session.json").read_text())
    assert all("disturbance_hz" not in e for e in plain["experiments"])
    assert all(len(e["disturbance_hz"]) == 4 for e in declared["experiments"])
    assert main(["simulate", "--scenario", "swell", "-o", str(tmp_path / "x"),
                 "--set", "sea_model=tsunami"]) == 2
    capsys.readouterr()
