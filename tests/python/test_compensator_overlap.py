"""Compensator.apply with ``out`` overlapping its input partially raises ValueError.

``Compensator.apply(buf[:n], out=buf[1:n+1])`` returned garbage without an error before; the
exact in-place call (``out`` is ``x``) and disjoint views of one buffer still work.
"""
from __future__ import annotations

import numpy as np
import pytest

import gyrocal

C = np.array([[1.0002, -3.1e-4, 2.2e-4], [4.5e-4, 0.9997, -1.3e-4], [-2.7e-4, 3.9e-4, 1.0005]])
BIAS = np.array([1.2e-5, -3.4e-5, 5.6e-6])
N = 50


def buffer(rows: int, cols: int = 3) -> np.ndarray:
    return np.sin(0.37 * np.arange(rows * cols)).reshape(rows, cols) * 0.01


@pytest.mark.parametrize("method", ["apply", "increment", "drift"])
@pytest.mark.parametrize("shift", [1, 2, N - 1])
def test_partial_overlap_refused(method, shift):
    comp = gyrocal.Compensator(C, BIAS)
    buf = buffer(N + shift)
    before = buf.copy()
    call = {"apply": lambda x, out: comp.apply(x, out=out),
            "increment": lambda x, out: comp.apply_increment(x, 0.01, out=out),
            "drift": lambda x, out: comp.drift_equivalent(x, out=out)}[method]
    with pytest.raises(ValueError, match="overlap"):
        call(buf[:N], buf[shift:N + shift])
    with pytest.raises(ValueError, match="overlap"):
        call(buf[shift:N + shift], buf[:N])
    np.testing.assert_array_equal(buf, before)  # nothing written


def test_overlap_by_part_of_a_row_and_reversed_views():
    comp = gyrocal.Compensator(C, BIAS)
    flat = buffer(N + 1).ravel()
    with pytest.raises(ValueError, match="overlap"):   # out shifted by one double
        comp.apply(flat[:3 * N].reshape(N, 3), out=flat[1:3 * N + 1].reshape(N, 3))
    buf = buffer(N)
    with pytest.raises(ValueError, match="overlap"):   # the same rows read backwards
        comp.apply(buf[::-1], out=buf)


def test_in_place_and_disjoint_views_allowed():
    comp = gyrocal.Compensator(C, BIAS)
    expected_of = lambda x: (x - BIAS) @ C.T  # noqa: E731 - independent truth
    buf = buffer(N)
    x = buf.copy()
    assert comp.apply(buf, out=buf) is not None
    np.testing.assert_allclose(buf, expected_of(x), rtol=1e-14, atol=1e-17)
    big = buffer(2 * N)
    x = big.copy()
    comp.apply(big[:N], out=big[N:])
    np.testing.assert_allclose(big[N:], expected_of(x[:N]), rtol=1e-14, atol=1e-17)
    strided = buffer(N, 6)
    x = strided.copy()
    comp.apply(strided[:, :3], out=strided[:, :3])      # in place in a strided view
    np.testing.assert_allclose(strided[:, :3], expected_of(x[:, :3]), rtol=1e-14, atol=1e-17)
    np.testing.assert_array_equal(strided[:, 3:], x[:, 3:])
