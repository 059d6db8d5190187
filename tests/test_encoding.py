"""Target encode/decode round trips (width scale, angle classes, multi-hot expansion)."""

import math

import numpy as np
import pytest
import torch

from sgdn.encoding import (
    WIDTH_SCALE,
    angle_to_bin,
    bin_to_angle,
    decode_width,
    encode_width,
    expand_angle_targets,
)


def test_width_round_trip_and_scale():
    assert WIDTH_SCALE == 150.0
    assert encode_width(75.0) == pytest.approx(0.5)
    w = np.array([0.0, 12.5, 149.0])
    np.testing.assert_allclose(decode_width(encode_width(w)), w)


@pytest.mark.parametrize("k", [36, 72, 120])
def test_bin_round_trip(k):
    idx = np.arange(k)
    np.testing.assert_array_equal(angle_to_bin(bin_to_angle(idx, k), k), idx)
    thetas = np.random.default_rng(0).uniform(0, 2 * math.pi, 1000)
    err = np.abs(np.angle(np.exp(1j * (bin_to_angle(angle_to_bin(thetas, k), k) - thetas))))
    assert err.max() <= math.pi / k + 1e-9


def test_bins_wrap_around():
    k = 36
    assert angle_to_bin(2 * math.pi - 1e-6, k) == 0
    assert angle_to_bin(-math.radians(10), k) == k - 1
    assert angle_to_bin(torch.tensor([2 * math.pi - 1e-4]), k).item() == 0
    with pytest.raises(ValueError):
        angle_to_bin(0.0, 1)


def test_expand_angle_targets_one_two_and_any():
    k = 8
    angles = torch.full((1, 4, 2, 2), float("nan"), dtype=torch.float16)
    angles[0, 0, 0, 0] = math.pi / 2  # one direction: class 2
    angles[0, 0, 0, 1] = 0.0  # two directions: classes 0 and 4
    angles[0, 1, 0, 1] = math.pi
    angles[0, 0, 1, 0] = 0.1  # two slots in the same class stay 1, not 2
    angles[0, 1, 1, 0] = 0.05
    any_angle = torch.zeros(1, 2, 2, dtype=torch.bool)
    any_angle[0, 1, 1] = True
    t = expand_angle_targets(angles, any_angle, k)
    assert t.shape == (1, k, 2, 2)
    assert t[0, :, 0, 0].tolist() == [0, 0, 1, 0, 0, 0, 0, 0]
    assert t[0, :, 0, 1].tolist() == [1, 0, 0, 0, 1, 0, 0, 0]
    assert t[0, :, 1, 0].tolist() == [1, 0, 0, 0, 0, 0, 0, 0]
    assert t[0, :, 1, 1].tolist() == [1] * k
