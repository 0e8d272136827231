#!/usr/bin/env python3
"""Writes the hand-made seed inputs of the fuzz harnesses into tests/fuzz/corpus/<name>/.

The byte layouts are those the harnesses read (fuzz_*.cpp, front to back, little-endian);
each seed is a plausible session, so that fuzzing starts from inputs that reach every branch
(whole periods, results, both methods, disturbances, taper, bad samples, time errors,
solver plans, compensator layouts) instead of from random bytes.  The committed corpus also
holds inputs found by fuzzing (merged with -merge=1); re-running this script only rewrites
the seed-*.bin files.  The estimator_state harness writes its own seeds (saved states are
valid only for the build that wrote them): GYROCAL_FUZZ_WRITE_SEEDS=DIR fuzz_estimator_state.

Usage: python3 tests/fuzz/make_corpus.py
"""
from __future__ import annotations

import pathlib
import struct

ROOT = pathlib.Path(__file__).resolve().parent / "corpus"

PLAUSIBLE = 0    # selector byte < 160: a plausible value derived from the byte
DEFAULT = 200    # 160..223: the default of gyrocal_estimator_config_init
RAW = 240        # >= 224: raw bytes follow


class Bytes:
    def __init__(self) -> None:
        self.b = bytearray()

    def u8(self, v: int) -> "Bytes":
        self.b += struct.pack("<B", v & 0xFF)
        return self

    def i8(self, v: int) -> "Bytes":
        self.b += struct.pack("<b", v)
        return self

    def u16(self, v: int) -> "Bytes":
        self.b += struct.pack("<H", v)
        return self

    def u32(self, v: int) -> "Bytes":
        self.b += struct.pack("<I", v)
        return self

    def i32(self, v: int) -> "Bytes":
        self.b += struct.pack("<i", v)
        return self

    def f64(self, v: float) -> "Bytes":
        self.b += struct.pack("<d", v)
        return self


# ---- estimator ------------------------------------------------------------------------------

def estimator_config(b: Bytes, *, fs=5, period=32, channels=DEFAULT, method=0, settle=0,
                     start=0, lpf_order=DEFAULT, lpf_cutoff=DEFAULT, lpf_settle=1,
                     harmonics=DEFAULT, drift=DEFAULT, n_dist=DEFAULT, dist=(DEFAULT,) * 4,
                     sidebands=DEFAULT, taper=DEFAULT, saturation=DEFAULT, amp_tol=DEFAULT,
                     freq_tol=DEFAULT, min_periods=DEFAULT, time_tol=DEFAULT, raw=None) -> None:
    """Selector bytes in the harness's order; raw maps a field name to a raw value."""
    raw = raw or {}
    b.u8(0)  # struct_size: correct

    def field(name, sel, kind="f64"):
        if name in raw:
            b.u8(RAW)
            getattr(b, kind)(raw[name])
        else:
            b.u8(sel)

    field("sample_rate_hz", fs)
    field("dither_period_s", period)
    field("channels", channels, "i32")
    field("dither_amplitude_rad", 70)
    field("method", method, "i32")
    field("settle_s", settle)
    field("dither_start_s", start)
    field("lpf_order", lpf_order, "i32")
    field("lpf_cutoff_hz", lpf_cutoff)
    field("lpf_settle_s", lpf_settle)
    field("harmonics", harmonics, "i32")
    field("drift_order", drift, "i32")
    field("n_disturbances", n_dist, "i32")
    for j in range(4):
        field(f"disturbance_hz[{j}]", dist[j])
    field("disturbance_sidebands", sidebands, "i32")
    field("taper_periods", taper, "i32")
    field("saturation_rad_s", saturation)
    field("amplitude_tol", amp_tol)
    field("frequency_tol", freq_tol)
    field("min_periods", min_periods, "i32")
    field("time_tol", time_tol)


def estimator_signal(b: Bytes, *, t0=100, amp=0, period=0, dist_amp=0, noise=20, seed=12345) -> None:
    b.u8(t0).u8(amp).u8(period)
    for k, (c, q, bias) in enumerate([(40, 3, 5), (-2, -7, -3), (-25, 1, 9)]):
        b.i8(c).i8(q).i8(bias)
    b.u8(dist_amp).u8(noise).u32(seed)


def push(b: Bytes, n: int, layout=0, perturb=()) -> None:
    b.u8(0).u16(n - 1).u8(layout)
    if not perturb:
        b.u8(0)
        return
    assert 1 <= len(perturb) <= 3
    b.u8(161 + len(perturb))  # the harness applies 1 + (byte % 3) perturbations
    for at, kind, extra in perturb:
        b.u16(at).u8(kind)
        if extra is not None:
            kind_type, value = extra
            getattr(b, kind_type)(value)


def result(b: Bytes) -> None:
    b.u8(150)


def estimator_seeds() -> dict[str, bytes]:
    seeds = {}

    b = Bytes()  # ls, 40 samples per period, 30 periods in uneven chunks with results
    estimator_config(b)
    estimator_signal(b)
    for i, n in enumerate([1, 7, 300, 1000, 93, 2000, 1]):
        push(b, n, layout=i % 4)
        result(b)
    b.u8(250)  # result twice
    seeds["seed-ls-chunks.bin"] = bytes(b.b)

    b = Bytes()  # paper, short lpf settle, 3 channels
    estimator_config(b, method=1, lpf_order=2, lpf_cutoff=10, lpf_settle=1)
    estimator_signal(b)
    for n in [500, 500, 1500]:
        push(b, n)
        result(b)
    seeds["seed-paper.bin"] = bytes(b.b)

    b = Bytes()  # ls with two disturbance lines, sidebands, taper 4, drift order 2, settle
    estimator_config(b, settle=2, harmonics=3, drift=2, n_dist=2, dist=(30, 65, 10, 10),
                     sidebands=2, taper=4, period=60)
    estimator_signal(b, dist_amp=30)
    for n in [2048, 2048, 2048]:
        push(b, n, layout=1)
        result(b)
    seeds["seed-ls-disturbance.bin"] = bytes(b.b)

    b = Bytes()  # bad samples and time errors; saturation on
    estimator_config(b, saturation=10, channels=1)
    estimator_signal(b)
    push(b, 800, perturb=[(100, 0, None)])           # NaN gyro
    push(b, 800, perturb=[(5, 1, None)])             # Inf dither
    push(b, 800, perturb=[(7, 2, None)])             # saturated
    push(b, 800, perturb=[(400, 7, ("u8", 2))])      # gap
    push(b, 800, perturb=[(0, 6, None)])             # duplicate
    push(b, 800, perturb=[(10, 5, ("i8", 40))])      # off the grid by 0.4 samples
    push(b, 800, perturb=[(3, 9, None)])             # NaN time
    result(b)
    b.u8(185)                                        # reset
    push(b, 1200, layout=3)
    b.u8(195)                                        # NULL calls
    b.u8(205)                                        # n = 0
    result(b)
    seeds["seed-bad-samples.bin"] = bytes(b.b)

    b = Bytes()  # no dither, then a weak one after a reset
    estimator_config(b, method=1)
    estimator_signal(b, amp=4)
    push(b, 2000)
    result(b)
    seeds["seed-no-dither.bin"] = bytes(b.b)

    b = Bytes()  # raw config values that must be rejected
    estimator_config(b, raw={"sample_rate_hz": float("nan")})
    seeds["seed-invalid-nan-rate.bin"] = bytes(b.b)
    b = Bytes()
    estimator_config(b, raw={"settle_s": 1e300, "dither_start_s": float("inf")})
    seeds["seed-invalid-start.bin"] = bytes(b.b)
    b = Bytes()
    estimator_config(b, raw={"taper_periods": 1000, "method": 7})
    seeds["seed-invalid-ints.bin"] = bytes(b.b)
    return seeds


# ---- solver ----------------------------------------------------------------------------------

def solver_seeds() -> dict[str, bytes]:
    def model(b: Bytes) -> None:
        for v in [3, 30, -17, 23, -2, -34, 11, 43, 5]:
            b.i8(v)

    def add(b: Bytes, axis_kind: int, psi_sel: int, stds=(20, 30, 40), raw_axis=None) -> None:
        b.u8(0)
        if raw_axis is None:
            b.u8(axis_kind)
        else:
            b.u8(200)
            for v in raw_axis:
                b.u8(250).f64(v)
        b.u8(psi_sel).i8(0)       # psi = sel * 45 deg
        b.u8(0).i8(3).i8(-2).i8(1)  # couplings from the model + noise
        for s in stds:
            b.u8(s)

    seeds = {}
    b = Bytes()  # the paper's plan, solve, residuals
    model(b)
    add(b, 0, 2)   # x axis, psi = 90 deg
    add(b, 0, 0)   # x axis, psi = 0
    add(b, 2, 0)   # z axis, psi = 0
    b.u8(160)
    b.u8(205).u8(1)
    b.u8(205).u8(3)
    seeds["seed-paper-plan.bin"] = bytes(b.b)

    b = Bytes()  # redundant positions and a diagonal axis
    model(b)
    for psi in range(8):
        add(b, 0, psi)
    add(b, 2, 0)
    add(b, 2, 1)
    add(b, 0, 0, raw_axis=(1.0, 1.0, 1.0))
    b.u8(160)
    seeds["seed-redundant.bin"] = bytes(b.b)

    b = Bytes()  # partial plan, unused channels, reset, NULLs
    model(b)
    add(b, 0, 2, stds=(20, 0, 2))   # one channel 0, one NaN
    b.u8(160)
    b.u8(225)                       # reset
    add(b, 2, 0, stds=(1, 3, 20))   # negative, inf
    b.u8(160)
    b.u8(235)                       # NULL calls
    seeds["seed-partial.bin"] = bytes(b.b)
    return seeds


# ---- compensator -----------------------------------------------------------------------------

def compensator_seeds() -> dict[str, bytes]:
    def near_identity(b: Bytes, model: bool) -> None:
        b.u8(1 if model else 0).u8(0)
        for v in [12, -5, 7, 3, -9, 4, -6, 8, 2]:
            b.i8(v)
        b.u8(1).i8(10).i8(-20).i8(5)  # small bias

    def block(b: Bytes, which: int, n: int, in_stride_sel: int, inplace: bool, out_stride_sel=0) -> None:
        b.u8(which).u8(n).u8(in_stride_sel)
        b.u8(0 if inplace else 1)
        if not inplace:
            b.u8(out_stride_sel)
        b.u16(0)  # input offset
        if not inplace:
            b.u16(700)  # output offset (clamped by the harness)
        b.u8(0)  # dt = 0.01
        for i in range(3 * n):
            b.u8((i * 37) % 240)

    seeds = {}
    b = Bytes()  # rates, increments, drift-equivalent, contiguous and strided, in place
    near_identity(b, model=False)
    block(b, 0, 96, 0, inplace=False, out_stride_sel=3)
    block(b, 1, 50, 4, inplace=False, out_stride_sel=7)
    block(b, 2, 33, 8, inplace=False, out_stride_sel=0)
    block(b, 0, 20, 0, inplace=True)
    b.u8(180).u8(7)          # get everything
    b.u8(200).u16(10)        # apply1 in place
    seeds["seed-layouts.bin"] = bytes(b.b)

    b = Bytes()  # updates: good, singular, non-finite, NULL; invalid strides
    near_identity(b, model=True)
    b.u8(121).u8(0)
    for v in [1, 2, 3, 4, 5, 6, 7, 8, 9]:
        b.i8(v)
    b.u8(0).u8(0)            # update_model near identity, NULL bias
    b.u8(122).u8(5)          # update_correction singular
    for v in [10, 20, 30, 40, 50, 60]:
        b.i8(v)
    b.i8(2).u8(0).i8(0)
    b.u8(0).u8(0)
    b.u8(123).u8(3)          # update_model raw: NaN entry
    for v in [float("nan")] + [1.0] * 8:
        b.f64(v)
    b.u8(0).u8(0)
    b.u8(124).u8(0)          # NULL matrix
    for v in range(9):
        b.i8(v)
    b.u8(0).u8(250)
    block(b, 0, 10, 10, inplace=False, out_stride_sel=0)   # stride 0: rejected
    block(b, 0, 10, 0, inplace=False, out_stride_sel=11)   # stride 1: rejected
    b.u8(220)                # NULL pointers
    seeds["seed-updates.bin"] = bytes(b.b)

    b = Bytes()  # scaled and permutation matrices
    b.u8(0).u8(4).i8(3)
    for v in range(9):
        b.i8(v)
    b.u8(0)
    block(b, 0, 12, 7, inplace=False, out_stride_sel=8)
    b.u8(125).u8(7).u8(3).u8(5).u8(2)  # update_model: signed permutation, raw bias
    for v in (1e-3, -2e-3, 3e-3):
        b.f64(v)
    b.u8(0)
    seeds["seed-scaled.bin"] = bytes(b.b)
    return seeds


# ---- calibration image --------------------------------------------------------------------

def calibration_image_seeds() -> dict[str, bytes]:
    """Mode byte 0: a raw buffer (the golden image of tests/c/golden, whole and cut short);
    1: edits of a valid image with the CRC re-stamped; 2: field edits for the writer."""
    golden = (pathlib.Path(__file__).resolve().parents[1] / "c" / "golden" /
              "calibration_image_v1.bin").read_bytes()
    seeds = {"seed-golden.bin": b"\0" + golden, "seed-golden-short.bin": b"\0" + golden[:200],
             "seed-golden-header.bin": b"\0" + golden[:16]}
    b = Bytes().u8(1)
    for off, v in ((24 + 8 * 4 + 7, 0x7F), (200, 0x11), (344 + 5, 0x41)):
        b.u16(off).u8(v)
    seeds["seed-edit-content.bin"] = bytes(b.b)
    b = Bytes().u8(1).u16(8).u8(2).u16(10).u8(0xFE)
    seeds["seed-edit-header.bin"] = bytes(b.b)
    b = Bytes().u8(2).u8(3)               # writer: three field edits
    b.u8(1).u8(4).u8(1).i8(5)             # C[4] += 5e-9
    b.u8(2).u8(0).u8(0).f64(1e-3)         # m_xy raw
    b.u8(6).u8(1).u8(2)                   # bias[1] = NaN
    b.u8(1).u32(0x1FF).u8(0).u8(1).u8(8)  # observable = all, time kept, 8-byte source
    b.b += b"gyrocal!"
    b.u8(1)
    seeds["seed-write-fields.bin"] = bytes(b.b)
    seeds["seed-write-plain.bin"] = bytes(Bytes().u8(2).u8(0).u8(0).u8(0).u8(0).u8(1).b)
    return seeds


def main() -> None:
    for name, seeds in (("estimator", estimator_seeds()), ("solver", solver_seeds()),
                        ("compensator", compensator_seeds()),
                        ("calibration_image", calibration_image_seeds())):
        d = ROOT / name
        d.mkdir(parents=True, exist_ok=True)
        for file, data in seeds.items():
            (d / file).write_bytes(data)
        print(f"{d}: {len(seeds)} seeds")


if __name__ == "__main__":
    main()
