"""Physics of the reference simulator gyrocal.sim, checked against independent truth.

Run: PYTHONPATH=python python -m pytest tests/python/test_sim_physics.py
"""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import gyrocal.sim as sim
from gyrocal.sim import gyro_model, kinematics
from gyrocal.sim.dither_loop import DitherLoop, GimbalAngle
from gyrocal.sim.ship_motion import ShipMotion
from gyrocal.sim.simulator import platform_body_rate, platform_factors

ARCSEC = np.pi / 648000.0
DEG = np.pi / 180.0
W_IE = 7.2921150e-5
MIS0 = {k: 0.0 for k in ("xy", "xz", "yx", "yz", "zx", "zy")}
AX0 = {"x": 0.0, "y": 0.0, "z": 0.0}

#: everything off except what a test switches back on
OFF = dict(motion=False, earth_rate=False, noise=False, ff_lag_s=0.0, gyro_lsb_rad_s=0.0,
           encoder_lsb_arcsec=0.0, coarse_offset_deg=0.0, gyro_max_rate_deg_s=0.0,
           bias_deg_h=AX0, misalignment_arcsec=MIS0, scale_factor_ppm=AX0)


def rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def mean_theta_dot(p, t, dt):
    """Analytic mean of the dither-loop rate over [t - dt/2, t + dt/2], written as
    (theta(b) - theta(a)) / dt with the difference formed without cancellation.  The loop
    solution is re-derived here (complex form) independently of the simulator."""
    A = p.dither_amplitude_deg * DEG
    w = 2 * np.pi / p.dither_period_s
    h = dt / 2
    s = t - p.settle_s
    wn, z = 2 * np.pi * p.dither_loop_hz, p.dither_loop_zeta
    if wn == 0:
        G, C, lam = 1.0 + 0j, 0j, -1.0 + 0j
    else:
        G = wn ** 2 / (wn ** 2 - w ** 2 + 2j * z * wn * w)
        lam = complex(-z * wn, wn * np.sqrt(1 - z * z))
        # theta_h = Re(C e^{lam s}); theta(0) = 0, theta'(0) = 0 -> 2x2 real system for C
        a = np.array([[1.0, 0.0], [lam.real, -lam.imag]])
        rhs = np.array([-A * G.imag, -A * w * G.real])
        cr, ci = np.linalg.solve(a, rhs)
        C = complex(cr, ci)

    def theta(x):
        x = np.asarray(x, float)
        v = A * (G.real * np.sin(w * x) + G.imag * np.cos(w * x)) + (C * np.exp(lam * x)).real
        return np.where(x >= 0, v, 0.0)

    diff = (2 * A * np.sin(w * h) * (G.real * np.cos(w * s) - G.imag * np.sin(w * s))
            + (C * np.exp(lam * s) * 2 * np.sinh(lam * h)).real)
    out = np.where(s - h >= 0, diff, 0.0)
    cross = (s - h < 0) & (s + h > 0)
    out = np.where(cross, theta(s + h), out)
    return out / dt


def test_static_platform_reads_projected_earth_rate():
    plan = [("p0", "x", 0.0), ("p45", "x", 45.0), ("p90", "z", 90.0), ("p137", "x", 137.5)]
    ov = dict(OFF, earth_rate=True, dither_amplitude_deg=0.0, experiments=plan,
              settle_s=1.0, dither_s=4.0, ff_lag_s=1e-3)
    ov.pop("misalignment_arcsec")
    ov.pop("scale_factor_ppm")
    for scen, K0 in (("paper2003", 15.0), ("lab", 0.0)):
        S = sim.simulate(scen, seed=5, overrides=ov)
        L = 39.0 * DEG
        for e, (_, _, psi) in zip(S.experiments, plan):
            b = (K0 + psi) * DEG          # R_NP = Rz(K0) Rz(psi): P is yawed by K0 + psi
            wP = W_IE * np.array([np.cos(L) * np.sin(b), np.cos(L) * np.cos(b), np.sin(L)])
            want = S.truth.M @ wP
            assert np.max(np.abs(e.gyro - want)) < 1e-18 + 1e-12 * np.abs(want).max()
            # independent of the azimuth matrix convention used inside the simulator:
            assert np.allclose(rz(b).T @ (W_IE * np.array([0, np.cos(L), np.sin(L)])), wP)


def test_misalignment_matrix_is_direction_cosines():
    mis = {"xy": 62.0, "xz": -41.0, "yx": 35.0, "yz": 58.0, "zx": -27.0, "zy": 49.0}
    sf = {"x": 120.0, "y": -80.0, "z": 60.0}
    M = gyro_model.misalignment_matrix(mis, sf)
    for i, a in enumerate("xyz"):
        k = sf[a] * 1e-6
        assert np.linalg.norm(M[i]) == pytest.approx(1 + k, rel=1e-15)
        for j, b in enumerate("xyz"):
            if i != j:
                assert M[i, j] / (1 + k) == pytest.approx(mis[a + b] * ARCSEC, rel=1e-14)
    S = sim.simulate("lab", duration_s=1.0, overrides={"settle_s": 0.0})
    np.testing.assert_array_equal(S.truth.M, M)
    assert S.truth.misalignment_arcsec == mis and S.truth.scale_factor_ppm == sf


@pytest.mark.parametrize("loop_hz", [0.0, 5.0, 2.0])
def test_pure_dither_one_misaligned_axis(loop_hz):
    ov = dict(OFF, **{"misalignment_arcsec.xy": 62.0}, dither_loop_hz=loop_hz)
    ov["misalignment_arcsec"] = MIS0
    S = sim.simulate("paper2003", duration_s=60.0, overrides=ov)
    p = sim.scenario_params("paper2003", dict(ov, dither_s=60.0))
    east, north = S.experiments[0], S.experiments[1]
    dt = 1.0 / S.sample_rate_hz
    md = mean_theta_dot(p, east.t, dt)
    m = 62.0 * ARCSEC
    scale = np.abs(md).max()
    assert scale > 0.02                       # the dither is really there (theta0 w0 = 0.027)
    # psi = 90 deg, X dither: d = (0, -1, 0): x senses -m_xy, y the full rate, z nothing
    assert np.max(np.abs(east.gyro[:, 0] + m * md)) <= 1e-12 * m * scale
    assert np.max(np.abs(east.gyro[:, 1] + md)) <= 1e-12 * scale
    assert np.max(np.abs(east.gyro[:, 2])) <= 1e-12 * m * scale
    # psi = 0, X dither: d = (1, 0, 0): x sees the full rate times its direction cosine
    # sqrt(1 - m_xy^2) (exact, not small-angle), y (m_yx = 0) nothing
    ux = np.sqrt(1 - m * m)
    assert np.max(np.abs(north.gyro[:, 0] - ux * md)) <= 1e-12 * scale
    assert np.max(np.abs(north.gyro[:, 0] - md)) > 0.5 * m * m * scale * 0.9
    assert np.max(np.abs(north.gyro[:, 1:])) <= 1e-12 * m * scale
    # nothing before the dither starts, and the command starts at settle with phase 0
    pre = east.t < p.settle_s - dt
    assert np.all(east.gyro[pre] == 0.0) and np.all(east.dither_cmd[east.t < p.settle_s] == 0.0)
    on = east.t >= p.settle_s
    w0 = 2 * np.pi / p.dither_period_s
    np.testing.assert_allclose(east.dither_cmd[on], 5 * DEG * np.sin(w0 * (east.t[on] - 20.0)),
                               rtol=0, atol=1e-15)


def test_full_rate_channel_and_couplings_psi90_x_dither():
    ov = dict(OFF)
    ov.pop("misalignment_arcsec")
    ov.pop("scale_factor_ppm")
    S = sim.simulate("paper2003", duration_s=40.0, overrides=ov)
    p = sim.scenario_params("paper2003", dict(ov, dither_s=40.0))
    e = S.experiments[0]
    assert (e.name, e.dither_axis, e.psi_deg) == ("east", "x", 90.0)
    md = mean_theta_dot(p, e.t, 1.0 / S.sample_rate_hz)
    mis = {k: v * ARCSEC for k, v in p.misalignment_arcsec.items()}
    k = {a: v * 1e-6 for a, v in p.scale_factor_ppm.items()}
    uy = np.sqrt(1 - mis["yx"] ** 2 - mis["yz"] ** 2)
    c = np.array([-(1 + k["x"]) * mis["xy"], -(1 + k["y"]) * uy, -(1 + k["z"]) * mis["zy"]])
    tol = 1e-12 * np.abs(md).max()
    assert np.max(np.abs(e.gyro - md[:, None] * c[None, :])) <= tol
    # the full-rate channel is -(1 + k_y) theta_dot up to second order in misalignment (5e-8)
    assert np.max(np.abs(e.gyro[:, 1] + (1 + k["y"]) * md)) <= 1e-7 * np.abs(md).max()
    # and it is the scale factor that shows, not only the unit rate
    assert np.max(np.abs(e.gyro[:, 1] + md)) > 50e-6 * np.abs(md).max()


@pytest.mark.parametrize("axis,psi", [("x", 90.0), ("x", 0.0), ("z", 0.0), ("y", 33.0)])
def test_body_rate_equals_finite_difference_of_attitude(axis, psi):
    p = sim.scenario_params("paper2003", {"isolation": 3e-3, "dither_loop_hz": 3.0})
    motion = ShipMotion.from_params(p, np.random.default_rng(11))
    gimbal = GimbalAngle.from_params(p)
    L = p.latitude_deg * DEG
    w_ie = kinematics.earth_rate_enu(L)
    # times in the coarse transient, just after the dither start and late; away from breakpoints
    t = np.array([0.3, 1.7, 4.0, 11.1, 20.05, 20.4, 37.3, 123.4, 601.9])
    h = 1e-3

    def R(tt):
        return kinematics.compose(platform_factors(tt, motion, gimbal, axis, psi * DEG))

    dR = (R(t - 2 * h) - 8 * R(t - h) + 8 * R(t + h) - R(t + 2 * h)) / (12 * h)
    R0 = R(t)
    Wx = np.einsum("nji,njk->nik", R0, dR)               # R^T dR/dt
    assert np.max(np.abs(Wx + np.transpose(Wx, (0, 2, 1)))) < 1e-9   # skew
    w_fd = np.stack([Wx[:, 2, 1], Wx[:, 0, 2], Wx[:, 1, 0]], axis=1)
    w_fd += np.einsum("nji,j->ni", R0, w_ie)             # + R^T Omega_ie^N
    w_an = platform_body_rate(t, motion, gimbal, axis, psi * DEG, w_ie)
    assert np.max(np.abs(w_an - w_fd)) < 1e-9
    assert np.max(np.abs(w_an)) > 1e-3                  # not a trivially small rate
    # compose() is a proper rotation and the dither axis is d = Rz(psi)^T a in P
    np.testing.assert_allclose(np.einsum("nij,nik->njk", R0, R0), np.broadcast_to(np.eye(3), R0.shape),
                               atol=1e-14)


def test_dither_axis_direction_in_platform():
    for axis, psi, d in (("x", 90.0, (0, -1, 0)), ("x", 0.0, (1, 0, 0)), ("z", 0.0, (0, 0, 1)),
                         ("z", 90.0, (0, 0, 1))):
        p = sim.scenario_params("lab", dict(OFF, dither_amplitude_deg=5.0))
        motion = ShipMotion.from_params(p, np.random.default_rng(0))
        gimbal = GimbalAngle.from_params(p)
        t = np.array([25.0, 31.0])
        _, thd = gimbal.evaluate(t)
        w = platform_body_rate(t, motion, gimbal, axis, psi * DEG, np.zeros(3))
        np.testing.assert_allclose(w, thd[:, None] * np.array(d, float)[None, :], atol=1e-17)


def test_dither_loop_closed_form_matches_ode():
    loop = DitherLoop(amplitude=5 * DEG, omega=2 * np.pi / 20, t_start=20.0, wn=2 * np.pi * 3.0, zeta=0.7)
    wn, z = loop.wn, loop.zeta

    def f(t, y):
        return [y[1], wn * wn * (loop.command(t) - y[0]) - 2 * z * wn * y[1]]

    te = np.linspace(20.0, 60.0, 401)
    sol = solve_ivp(f, (20.0, 60.0), [0.0, 0.0], t_eval=te, rtol=1e-12, atol=1e-15, method="DOP853",
                    max_step=0.01)
    th, thd = loop.evaluate(te)
    assert np.max(np.abs(th - sol.y[0])) < 1e-11
    assert np.max(np.abs(thd - sol.y[1])) < 1e-10
    # steady state: |G| and phase of the 2nd-order loop at w0
    r = loop.omega / wn
    G = loop.steady_state_gain()
    assert abs(G) == pytest.approx(1 / np.sqrt((1 - r * r) ** 2 + (2 * z * r) ** 2), rel=1e-14)
    assert np.angle(G) == pytest.approx(-np.arctan2(2 * z * r, 1 - r * r), rel=1e-12)
    # theta_dot is the derivative of theta (also across the start: C1 continuity)
    tt = np.array([19.9995, 20.0005, 20.3, 33.3])
    hh = 1e-6
    fd = (loop.evaluate(tt + hh)[0] - loop.evaluate(tt - hh)[0]) / (2 * hh)
    assert np.max(np.abs(fd - loop.evaluate(tt)[1])) < 1e-8


def test_coarse_transient_and_encoder():
    S = sim.simulate("paper2003", seed=2, duration_s=40.0)
    p = sim.scenario_params("paper2003")
    for e in S.experiments:
        q = 0.5 * ARCSEC
        k = e.dither / q
        np.testing.assert_allclose(k, np.round(k), atol=1e-6)        # on the encoder grid
        assert e.dither[0] == pytest.approx(3.0 * DEG, abs=q)        # starts at the offset
        settle = e.t < e.settle_s
        # large rates in the full-rate channel while the gimbal converges
        full = {("x", 90.0): 1, ("x", 0.0): 0, ("z", 0.0): 2}[(e.dither_axis, e.psi_deg)]
        if e.dither_axis == "x":
            assert np.max(np.abs(e.gyro[settle & (e.t < 6), full])) > 5e-3
        # converged to within the encoder resolution when the dither starts
        i = int(round(e.settle_s * S.sample_rate_hz))
        assert abs(e.dither[i]) <= 0.5 * ARCSEC
    # encoder error at most half an LSB against the true angle
    g = GimbalAngle.from_params(p)
    th, _ = g.evaluate(S.experiments[0].t)
    assert np.max(np.abs(S.experiments[0].dither - th)) <= 0.25 * ARCSEC * (1 + 1e-9)


@pytest.mark.parametrize("f_hz,tol_amp", [(0.05, 1e-6), (1.0, 3e-4)])
def test_force_feedback_lag_matches_continuous_first_order(f_hz, tol_amp):
    tau, dt = 1e-3, 0.01
    t = np.arange(20000) * dt
    x = np.cos(2 * np.pi * f_hz * t)[:, None]
    y = gyro_model.ff_lag(x, tau, dt)[:, 0]
    # fit amplitude/phase on whole periods after the start
    n0 = 1000
    n = (len(t) - n0) // int(round(1 / (f_hz * dt))) * int(round(1 / (f_hz * dt)))
    tt, yy = t[n0:n0 + n], y[n0:n0 + n]
    A = np.column_stack([np.cos(2 * np.pi * f_hz * tt), np.sin(2 * np.pi * f_hz * tt)])
    a, b = np.linalg.lstsq(A, yy, rcond=None)[0]
    H = 1 / (1 + 2j * np.pi * f_hz * tau)                       # continuous lag
    assert complex(a, -b) / H == pytest.approx(1.0, abs=tol_amp)
    assert np.angle(complex(a, -b)) == pytest.approx(np.angle(H), rel=0.02)
    # starts in steady state and tau = 0 is the identity
    assert gyro_model.ff_lag(np.ones((5, 3)), tau, dt) == pytest.approx(np.ones((5, 3)), abs=1e-15)
    assert gyro_model.ff_lag(x, 0.0, dt) is x


def test_angle_random_walk_level_and_whiteness():
    arw = 0.01                                  # deg/sqrt(h)
    ov = dict(OFF, noise=True, arw_deg_rth=arw, bias_rw_deg_h_rth=0.0, dither_amplitude_deg=0.0,
              settle_s=0.0)
    S = sim.simulate("lab", seed=9, duration_s=60.0, overrides=ov)
    want = arw * DEG / 60.0
    assert S.truth.arw_rad_rts == pytest.approx(want, rel=1e-15)
    g = np.concatenate([e.gyro for e in S.experiments])
    sd = g.std(axis=0)
    np.testing.assert_allclose(sd, want / np.sqrt(0.01), rtol=0.02)
    r1 = np.mean(g[1:] * g[:-1], axis=0) / np.mean(g * g, axis=0)
    assert np.all(np.abs(r1) < 0.03)
    # noise off: the truth says so and the output is clean
    S0 = sim.simulate("lab", seed=9, duration_s=5.0, overrides=dict(ov, noise=False))
    assert S0.truth.arw_rad_rts == 0.0 and not np.any(S0.experiments[0].gyro)


def test_bias_drift_statistics():
    dt, n, q, sig, tau = 0.01, 2000, 2e-8, 3e-8, 5.0
    ends, starts, mk = [], [], []
    for k in range(300):
        rng = np.random.default_rng(k)
        ends.append(gyro_model.bias_drift(n, dt, q, 0.0, tau, rng)[-1])
        d = gyro_model.bias_drift(n, dt, 0.0, sig, tau, np.random.default_rng(k))
        starts.append(d[0])
        mk.append(d[-1])
    ends, starts, mk = map(np.asarray, (ends, starts, mk))
    assert np.var(ends) == pytest.approx(q * q * n * dt, rel=0.12)       # random walk: q^2 T
    assert np.var(starts) == pytest.approx(sig * sig, rel=0.12)          # stationary Markov
    assert np.var(mk) == pytest.approx(sig * sig, rel=0.12)


def test_saturation_and_output_quantisation():
    lsb = 1e-6
    S = sim.simulate("paper2003", duration_s=30.0, overrides={"gyro_lsb_rad_s": lsb,
                                                             "gyro_max_rate_deg_s": 2.0})
    for e in S.experiments:
        k = e.gyro / lsb
        np.testing.assert_allclose(k, np.round(k), atol=1e-6)
        assert np.max(np.abs(e.gyro)) <= 2.0 * DEG + lsb
    az = S.experiments[2]
    assert np.any(np.abs(az.gyro[:, 2]) >= 2.0 * DEG - lsb)    # the ship's yaw rate saturates


@pytest.mark.parametrize("seed", [0, 3])
def test_paper2003_couplings_recovered_by_regression(seed):
    """End-to-end: the noise-free paper2003 records carry the true couplings c_i = M[i,:] . d
    at the dither line.  The regression models the ship lines, their intermodulation
    f_K +- f_p (yaw rate seen through the residual tilt) and their dither sidebands, and starts
    1 s after the dither start (the loop's start transient times the yaw rate is a pulse that
    is not a line; see docs/simulator.md).  What is left (~0.01") is the 1 ms feedback lag
    turning the 30" earth-rate quadrature term by w0*tau."""
    S = sim.simulate("paper2003", seed=seed, overrides={"noise": False, "declare_sea": True})
    tr = S.truth.M
    for e, i in zip(S.experiments, (0, 1, 0)):
        m = e.t >= e.settle_s + 1.0
        t = e.t[m] - e.settle_s
        f0 = 1.0 / e.dither_period_s
        d = list(e.disturbance_hz)
        base = d + [abs(a - b) for a in d for b in d if a > b] + [a + b for a in d for b in d if a > b]
        freqs = [f0, 2 * f0, 3 * f0] + [f + s * f0 for f in base for s in range(-3, 4)]
        A = np.column_stack([np.ones_like(t), t] + [fn(2 * np.pi * f * t) for f in freqs
                                                    for fn in (np.cos, np.sin)])
        cg = np.linalg.lstsq(A, e.gyro[m, i], rcond=None)[0]
        ct = np.linalg.lstsq(A, e.dither[m], rcond=None)[0]
        c = (cg[2] - 1j * cg[3]) / (2j * np.pi * f0 * (ct[2] - 1j * ct[3]))
        psi = e.psi_deg * DEG
        a = np.array({"x": [1, 0, 0], "z": [0, 0, 1]}[e.dither_axis], float)
        want = tr[i] @ (rz(psi).T @ a)                          # c_i = M[i,:] . d
        assert abs(want) > 30 * ARCSEC
        assert abs(c.real - want) < 0.03 * ARCSEC, (e.name, c.real / ARCSEC, want / ARCSEC)
        # quadrature: the earth rate's vertical (x dither) / horizontal (z dither) component
        # times sin(theta), i.e. in phase with theta: -w_ie sin L / w0 = -30.1" for x dither
        if e.dither_axis == "x":
            q = -W_IE * np.sin(39 * DEG) / (2 * np.pi * f0)
            assert c.imag == pytest.approx(q, abs=0.05 * ARCSEC)


def test_reproducible_and_seed_dependent():
    a = sim.simulate("moored", seed=3, duration_s=20.0)
    b = sim.simulate("moored", seed=3, duration_s=20.0)
    c = sim.simulate("moored", seed=4, duration_s=20.0)
    for ea, eb, ec in zip(a.experiments, b.experiments, c.experiments):
        np.testing.assert_array_equal(ea.gyro, eb.gyro)
        np.testing.assert_array_equal(ea.dither, eb.dither)
        assert not np.array_equal(ea.gyro, ec.gyro)
    # experiments use different streams
    assert not np.allclose(a.experiments[0].gyro[:, 2], a.experiments[1].gyro[:, 2])
    # the motion stream does not depend on the noise switches
    n1 = sim.simulate("moored", seed=3, duration_s=20.0, overrides={"noise": False, "gyro_lsb_rad_s": 0})
    n2 = sim.simulate("moored", seed=3, duration_s=20.0, overrides={"arw_deg_rth": 0.0,
                                                                    "bias_rw_deg_h_rth": 0.0,
                                                                    "gyro_lsb_rad_s": 0})
    np.testing.assert_array_equal(n1.experiments[0].gyro, n2.experiments[0].gyro)


def test_scenarios_and_overrides():
    assert sim.scenario_names() == ["paper2003", "lab", "moored", "sea_lines", "swell"]
    with pytest.raises(ValueError, match="no_such_knob"):
        sim.scenario_params("paper2003", {"no_such_knob": 1})
    with pytest.raises(ValueError, match="misalignment_arcsec.qq"):
        sim.scenario_params("paper2003", {"misalignment_arcsec.qq": 1})
    with pytest.raises(ValueError, match="atlantis"):
        sim.scenario_params("atlantis")
    with pytest.raises(ValueError, match="sample_rate_hz"):
        sim.scenario_params("lab", {"sample_rate_hz": -1})
    p = sim.scenario_params("paper2003", {"arw_deg_rth": "0.001", "dither_s": 200,
                                          "misalignment_arcsec.xy": "70", "noise": "off"})
    assert p.arw_deg_rth == 0.001 and p.dither_s == 200.0 and p.noise is False
    assert p.misalignment_arcsec["xy"] == 70.0 and p.misalignment_arcsec["xz"] == -41.0
    assert sim.scenario_params("paper2003").misalignment_arcsec["xy"] == 62.0  # defaults untouched
    S = sim.simulate("paper2003", duration_s=2.0, overrides={"dither_s": 999.0})
    assert S.experiments[0].t.size == 2200 and S.experiments[0].t[-1] == pytest.approx(21.99)
    assert [e.name for e in S.experiments] == ["east", "north", "azimuth"]
    assert [(e.dither_axis, e.psi_deg) for e in S.experiments] == [("x", 90.0), ("x", 0.0), ("z", 0.0)]
    # the sea is declared only when asked; its lines are always in the experiment's truth
    assert S.experiments[0].disturbance_hz == []
    assert S.experiments[0].sea["lines_hz"] == [1 / 8, 1 / 7, 1 / 7 - 1 / 8, 1 / 7 + 1 / 8]
    declared = {"declare_sea": True}
    assert sim.simulate("paper2003", duration_s=1.0, overrides=declared).experiments[0].disturbance_hz \
        == [1 / 8, 1 / 7, 1 / 7 - 1 / 8, 1 / 7 + 1 / 8]
    assert sim.simulate("lab", duration_s=1.0, overrides=declared).experiments[0].disturbance_hz == []
    assert sim.simulate("moored", duration_s=1.0, overrides=declared).experiments[0].disturbance_hz \
        == [1 / 11, 1 / 9, 1 / 6, 1 / 6 - 1 / 9]
    e = S.experiments[0]
    assert e.gyro.dtype == np.float64 and e.gyro.flags["C_CONTIGUOUS"] and e.gyro.shape == (2200, 3)
