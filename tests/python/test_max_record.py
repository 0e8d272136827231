"""max_record_s has a documented maximum (GYROCAL_MAX_RECORD_S = 43200 s, gyrocal.h): the
sea stage's workspace is sized from it, so a larger value -- given to DitherEstimator or read
from a pickled state -- is refused with InvalidInputError naming the field and the limit,
instead of the library trying to allocate gigabytes."""
from __future__ import annotations

import math
import pickle
import struct
import zlib

import pytest

import gyrocal
from gyrocal import DitherEstimator

BASE = dict(sample_rate_hz=100.0, dither_period_s=20.0, dither_amplitude_rad=math.radians(5.0))


@pytest.mark.parametrize("value", [43200.000001, 86400.0, 1e6, 1e300, math.inf])
def test_constructor_refuses_a_record_beyond_the_maximum(value):
    with pytest.raises(gyrocal.InvalidInputError, match=r"max_record_s .*outside \(0, 43200\] s"):
        DitherEstimator(**BASE, max_record_s=value)


def test_too_many_blocks_is_refused_naming_the_limit():
    # 1 ms blocks at 1 kHz: 640096 blocks for 600 s, above 2^19 (the C test gives the count)
    with pytest.raises(gyrocal.InvalidInputError, match=r"max_record_s 600 s .* at most 524288"):
        DitherEstimator(**{**BASE, "sample_rate_hz": 1000.0}, block_s=0.001, max_record_s=600.0)


def test_a_pickle_asking_for_a_huge_record_is_refused():
    est = DitherEstimator(**BASE, max_record_s=32.0, settle_s=0.0)
    blob = pickle.dumps(est)
    state = est._core.state()
    assert blob.count(state) == 1
    old = struct.pack("=d", 32.0)
    assert state.count(old) == 1  # the saved max_record_s
    bad = bytearray(state.replace(old, struct.pack("=d", 1e6)))
    bad[-4:] = struct.pack("=I", zlib.crc32(bytes(bad[:-4])))  # a well-formed blob
    with pytest.raises(gyrocal.InvalidInputError, match=r"max_record_s 1e\+06 s .*43200"):
        pickle.loads(blob.replace(state, bytes(bad)))
    # the untouched pickle loads, and runs as the original
    back = pickle.loads(blob)
    assert back.config["max_record_s"] == 32.0


@pytest.mark.parametrize("value", [43200.000001, 86400.0, math.inf])
def test_reference_refuses_what_the_c_library_refuses(value):
    # the pure-numpy reference mirrors the C configuration checks, this limit included
    from gyrocal.reference.common import MAX_RECORD_S, EstimatorConfig

    assert MAX_RECORD_S == 43200.0
    EstimatorConfig(**BASE, max_record_s=43200.0)   # the limit itself is allowed
    with pytest.raises(ValueError, match="max_record_s"):
        EstimatorConfig(**BASE, max_record_s=value)
    with pytest.raises(gyrocal.InvalidInputError, match="max_record_s"):
        DitherEstimator(**BASE, max_record_s=value)
