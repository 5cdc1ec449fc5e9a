"""core.volume.ramp_fit: a 256-entry table as colour-ramp stops, against planted piecewise-linear
tables (their knots are the answer) and the core's presets."""
import numpy as np
import pytest

from core.volume.ramp_fit import MAX_STOPS, fit_stops, ramp_stops, table_from_stops
from core.volume.transfer_function import TransferFunction


def _planted(rng, n_knots, size=256, channels=4):
    knots = np.sort(rng.choice(np.arange(1, size - 1), n_knots - 2, replace=False))
    knots = np.concatenate([[0], knots, [size - 1]])
    values = rng.uniform(0, 1, (n_knots, channels))
    x = np.arange(size)
    table = np.stack([np.interp(x, knots, values[:, c]) for c in range(channels)], axis=1)
    return knots, table


@pytest.mark.parametrize("n_knots", [2, 5, 12, 32])
def test_planted_knots_are_found_and_the_table_reproduced(n_knots):
    rng = np.random.default_rng(n_knots)
    knots, table = _planted(rng, n_knots)
    found = fit_stops(table)
    assert set(found) <= set(knots.tolist())  # never a stop where the table has no knot
    assert len(found) <= MAX_STOPS and found == sorted(found) and found[0] == 0 and found[-1] == 255
    positions, colours = ramp_stops(table)
    np.testing.assert_allclose(table_from_stops(positions, colours), table, atol=1e-5)


@pytest.mark.parametrize("name", ["hapt", "grayscale", "cool-warm"])
def test_presets_fit_in_a_blender_ramp(name):
    rgba = np.asarray(TransferFunction.preset(name).rgba, dtype=np.float64)
    positions, colours = ramp_stops(rgba)
    assert len(positions) <= MAX_STOPS
    np.testing.assert_allclose(table_from_stops(positions, colours, len(rgba)), rgba, atol=1e-5)


def test_a_curved_table_uses_every_stop_and_values_are_clipped():
    x = np.linspace(0, 1, 256)
    table = np.stack([np.sin(6 * x) * 0.5 + 0.5, x ** 3, 1.5 * x - 0.25, np.sqrt(x)], axis=1)
    positions, colours = ramp_stops(table, max_stops=8)
    assert len(positions) == 8
    assert colours.min() >= 0 and colours.max() <= 1  # a ramp holds [0, 1]
    assert np.all(np.diff(positions) > 0) and positions[0] == 0 and positions[-1] == 1
    # more stops fit better (the greedy worst-entry rule)
    err = [np.abs(table_from_stops(*ramp_stops(table, max_stops=m)) - np.clip(table, 0, 1)).max()
           for m in (4, 16, 32)]
    assert err[0] > err[1] > err[2]


def test_bad_tables_are_refused():
    with pytest.raises(ValueError):
        fit_stops(np.zeros(256))
    with pytest.raises(ValueError):
        fit_stops(np.zeros((256, 4)), max_stops=1)
