"""Transfer functions (thesis 2.1): the VTK unit-distance opacity convention, linear sampling,
exact transparent-interval queries (against dense brute-force sampling), presets, .tf files."""
import numpy as np
import pytest

from core.volume.transfer_function import TransferFunction, TransferFunctionError


def random_tf(seed=0, zero_runs=True, **kw):
    rng = np.random.default_rng(seed)
    rgba = rng.uniform(0, 1, (256, 4)).astype(np.float32)
    if zero_runs:
        for lo, hi in ((0, 30), (80, 81), (100, 140), (200, 201), (250, 256)):
            rgba[lo:hi, 3] = 0.0
    return TransferFunction(rgba, **kw)


def test_attenuation_is_vtk_unit_distance_convention():
    tf = random_tf(unit_distance=0.25, opacity_scale=3.0)
    a = tf.rgba[:, 3].astype(np.float64)
    expected = -np.log(1 - np.minimum(a, 0.9999)) / 0.25 * 3.0
    np.testing.assert_allclose(tf.attenuation(), expected, rtol=1e-6)
    # a slab of unit_distance (opacity_scale 1) has exactly opacity a
    tf1 = random_tf(unit_distance=0.5)
    np.testing.assert_allclose(1 - np.exp(-tf1.attenuation() * 0.5), np.minimum(tf1.rgba[:, 3], 0.9999), atol=1e-6)


def test_table_colour_and_sample():
    tf = random_tf(brightness=1.5)
    tab = tf.table()
    assert tab.shape == (256, 4) and tab.dtype == np.float32
    np.testing.assert_allclose(tab[:, :3], tf.rgba[:, :3] * 1.5, rtol=1e-6)
    np.testing.assert_allclose(tab[:, 3], tf.attenuation())
    rgb, tau = tf.sample(np.arange(256) / 255)
    np.testing.assert_allclose(rgb, tab[:, :3], rtol=1e-6)
    np.testing.assert_allclose(tau, tab[:, 3], rtol=1e-6)
    mid = (np.arange(255) + 0.5) / 255
    rgb, tau = tf.sample(mid)
    np.testing.assert_allclose(tau, (tab[:-1, 3] + tab[1:, 3]) / 2, rtol=1e-5)
    rgb, tau = tf.sample(np.array([-1.0, 2.0]))  # clamped
    np.testing.assert_allclose(tau, tab[[0, 255], 3], rtol=1e-6)


def test_transparent_matches_dense_sampling():
    tf = random_tf(3)
    rng = np.random.default_rng(1)
    a = rng.uniform(-0.05, 1.05, 3000)
    b = a + rng.exponential(0.03, 3000) * rng.choice([-1, 1], 3000)
    # intervals starting/ending exactly on entries and inside zero runs
    a[:6] = np.array([0, 29, 100, 100.5, 250, 139]) / 255
    b[:6] = np.array([29, 29.999, 139, 139, 255, 139.5]) / 255
    a[1] = 28 / 255  # [28, 29.999] reaches entry 30 (nonzero) with weight .999
    got = tf.transparent(a, b)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    u = np.linspace(0, 1, 2001)
    s = lo[:, None] + (hi - lo)[:, None] * u[None, :]
    _, tau = tf.sample(s)
    # dense samples cannot see a nonzero that only touches an interval's end, so add the ends
    # and the entries inside the interval exactly
    entries = np.arange(256) / 255
    inside = (entries[None, :] >= lo[:, None]) & (entries[None, :] <= hi[:, None])
    ent_tau = np.where(inside, tf.attenuation()[None, :], 0)
    brute = (tau.max(axis=1) == 0) & (ent_tau.max(axis=1) == 0)
    np.testing.assert_array_equal(got, brute)
    assert got[0] and not got[1] and got[2] and got[3] and got[4] and not got[5]


def test_from_points_and_presets():
    tf = TransferFunction.from_points([(0.0, (0, 0, 0), 0.0), (1.0, (1, 0.5, 0), 1.0)])
    s = np.arange(256) / 255
    np.testing.assert_allclose(tf.rgba[:, 0], s, atol=1e-6)
    np.testing.assert_allclose(tf.rgba[:, 1], s / 2, atol=1e-6)
    np.testing.assert_allclose(tf.rgba[:, 3], s, atol=1e-6)
    h = TransferFunction.preset("hapt")
    # notes.md: quarters red->yellow .8->.6, yellow->green .6->.4, green->cyan .4->.9, cyan->blue .9->.7
    np.testing.assert_allclose(h.rgba[0], [1, 0, 0, 0.8], atol=1e-6)
    np.testing.assert_allclose(h.rgba[64], [1, 1, 0, 0.6], atol=1e-6)
    np.testing.assert_allclose(h.rgba[128], [0, 1, 0, 0.4], atol=1e-6)
    np.testing.assert_allclose(h.rgba[192], [0, 1, 1, 0.9], atol=1e-6)
    np.testing.assert_allclose(h.rgba[255], [0, 0, 1, 0.7], atol=1e-6)
    np.testing.assert_allclose(h.rgba[32], [1, 0.5, 0, 0.7], atol=1e-6)
    for name in ("grayscale", "cool-warm"):
        t = TransferFunction.preset(name, opacity_scale=2)
        assert t.opacity_scale == 2 and t.rgba.shape == (256, 4)
    with pytest.raises(TransferFunctionError, match="unknown transfer function preset"):
        TransferFunction.preset("nope")


def test_tf_file_round_trip_and_errors(tmp_path):
    tf = random_tf(5)
    p = tmp_path / "a.tf"
    tf.save(p)
    lines = p.read_text().splitlines()
    assert lines[0] == "256" and len(lines) == 257 and len(lines[1].split()) == 4
    back = TransferFunction.load(p)
    np.testing.assert_allclose(back.rgba, tf.rgba, atol=1e-7)
    assert TransferFunction.from_spec(str(p)).rgba.shape == (256, 4)
    assert TransferFunction.from_spec("HAPT").name == "hapt"
    bad = tmp_path / "bad.tf"
    bad.write_text("128\n" + "0 0 0 0\n" * 128)
    with pytest.raises(TransferFunctionError, match="bad.tf.*256"):
        TransferFunction.load(bad)
    bad.write_text("256\n" + "0 0 0 0\n" * 255)
    with pytest.raises(TransferFunctionError, match="bad.tf.*1024"):
        TransferFunction.load(bad)
    bad.write_text("256\n" + "0 0 0 2\n" * 256)
    with pytest.raises(TransferFunctionError, match=r"bad.tf.*\[0, 1\]"):
        TransferFunction.load(bad)
    with pytest.raises(TransferFunctionError, match="neither a preset"):
        TransferFunction.from_spec(str(tmp_path / "missing.tf"))
