"""The one force colour mapping: grey at zero, red in compression, blue in tension."""

import numpy as np
import pytest

from vtt.colors import COMPRESSION_RGB, TENSION_RGB, ZERO_RGB, force_colors
from vtt.errors import DisplayError


def test_force_colors_are_grey_at_zero_red_in_compression_blue_in_tension():
    colors = force_colors(np.array([0.0, 25.0, -25.0, 1000.0, -1000.0]), force_scale=25.0)
    assert colors.shape == (5, 4) and np.all(colors[:, 3] == 1.0)
    np.testing.assert_allclose(colors[0, :3], [0.6, 0.6, 0.6])
    assert colors[1, 0] > 0.8 and colors[1, 2] < 0.1
    assert colors[2, 2] > 0.8 and colors[2, 0] < 0.1
    np.testing.assert_allclose(colors[3], colors[1])  # saturates at the scale
    np.testing.assert_allclose(colors[4], colors[2])


def test_force_colors_move_linearly_from_grey_to_the_end_colour():
    rng = np.random.default_rng(0)
    scale = 40.0
    forces = rng.uniform(-scale, scale, 50)
    colors = force_colors(forces, scale)[:, :3]
    for force, rgb in zip(forces, colors, strict=True):
        end = np.array(COMPRESSION_RGB if force > 0 else TENSION_RGB)
        expected = (1 - abs(force) / scale) * np.array(ZERO_RGB) + abs(force) / scale * end
        np.testing.assert_allclose(rgb, expected, atol=1e-12)


@pytest.mark.parametrize("scale", [0.0, -1.0, float("nan"), float("inf"), "big"])
def test_a_force_scale_that_is_not_a_positive_number_is_refused(scale):
    with pytest.raises(DisplayError, match="force_scale must be a finite number > 0"):
        force_colors(np.zeros(2), force_scale=scale)
