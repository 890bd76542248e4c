"""acoustics.streams: numpy's seeded streams reproduced bit for bit in numba."""

import numpy as np
import pytest

from acoustics import streams


@pytest.mark.parametrize(
    "prefix, suffix",
    [((0,), (1,)), ((0,), ()), ((7,), (1,)), ((2**33 + 5,), ()), ((0, 3, 5, 8), (1,))],
)
def test_streams_equal_numpy(rng, prefix, suffix):
    keys = np.r_[0, 1, 2**32 - 1, 2**32, 2**45 + 3, rng.integers(0, 2**35, 300)]
    st = streams.stream_states(prefix, keys, suffix)
    for j, k in enumerate(keys):
        ref = np.random.default_rng((*prefix, int(k), *suffix)).random(41)
        u = streams.uniforms(st[j], 0, np.empty(41))
        assert np.array_equal(u, ref)
        # from any position (the jump-ahead) the same numbers as drawing them all
        for pos in (1, 5, 17, 40):
            v = streams.uniforms(st[j], pos, np.empty(41 - pos))
            assert np.array_equal(v, ref[pos:])


def test_streams_jump_far():
    st = streams.stream_states((0,), np.array([12345]), (1,))
    ref = np.random.default_rng((0, 12345, 1)).random(5000)
    assert np.array_equal(streams.uniforms(st[0], 4321, np.empty(679)), ref[4321:])


def test_streams_negative_key_left_to_numpy():
    assert streams.stream_states((0,), np.array([3, -1]), (1,)) is None
    with pytest.raises(ValueError):
        streams._int_words(-2)
