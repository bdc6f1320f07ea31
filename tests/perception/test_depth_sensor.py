"""The depth-camera measurement model of the drawn recordings, against its own equations:
noise ∝ Z², the disparity lattice, flying and missing pixels only at silhouettes, range."""

from __future__ import annotations

import numpy as np
import pytest

from perception.depth_sensor import SENSORS

FX = 500.0


@pytest.mark.parametrize("name", sorted(SENSORS))
@pytest.mark.parametrize("distance", [1.2, 2.5, 4.0])
def test_a_flat_wall_is_noisy_as_z_squared_and_on_the_disparity_lattice(name, distance):
    sensor = SENSORS[name]
    rng = np.random.default_rng(0)
    z = sensor.measure(np.full((200, 200), distance), FX, rng)
    assert np.isfinite(z).all()  # no edges, in range: every pixel reads
    disparity = FX * sensor.baseline / z
    steps = disparity / sensor.subpixel
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)
    sigma = sensor.noise_per_m2 * distance**2
    step = sensor.quantisation_step(np.array(distance), FX)
    expected = np.sqrt(sigma**2 + step**2 / 12)  # noise plus the lattice's uniform error
    assert np.std(z) == pytest.approx(expected, rel=0.25)
    assert abs(np.mean(z) - distance) < 0.3 * step + 3 * sigma / 200


@pytest.mark.parametrize("name", sorted(SENSORS))
def test_silhouette_pixels_are_missing_or_fly_between_the_surfaces(name):
    sensor = SENSORS[name]
    depth = np.full((100, 100), 3.5)
    depth[:, :50] = 2.0  # an arm's edge in front of the wall
    z = sensor.measure(depth, FX, np.random.default_rng(1))
    edge = np.zeros_like(depth, bool)
    edge[:, 49:51] = True
    tolerance = 5 * sensor.noise_per_m2 * 3.5**2 + sensor.quantisation_step(np.array(3.5), FX)
    off_edge = z[~edge]
    assert np.isfinite(off_edge).all()
    assert np.all((np.abs(off_edge - 2.0) < tolerance) | (np.abs(off_edge - 3.5) < tolerance))
    lost = np.isnan(z[edge]).mean()
    assert lost == pytest.approx(sensor.edge_loss, abs=0.1)
    between = z[edge][np.isfinite(z[edge])]
    flying = (between > 2.0 + tolerance) & (between < 3.5 - tolerance)
    assert flying.mean() > 0.2  # a good part of the edge pixels read neither surface


def test_nothing_is_read_out_of_range():
    sensor = SENSORS["kinect-v1"]
    depth = np.full((40, 40), 2.0)
    depth[:, :10], depth[:, 30:], depth[:10, 10:30] = 0.3, 6.0, np.nan
    z = sensor.measure(depth, FX, np.random.default_rng(2))
    assert np.isnan(z[:, :9]).all() and np.isnan(z[:, 31:]).all() and np.isnan(z[:9, 10:30]).all()
    assert np.isfinite(z[12:, 12:28]).all()  # in range, away from the edges
