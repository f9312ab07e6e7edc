"""TieLookup: agent-frame rasters of the mean-one, sensor-prefiltered tie histograms."""
import numpy as np
import pytest

from socialfg.errors import InputError
from socialfg.geometry import to_local
from socialfg.ties.lookup import LOG_FLOOR, TieLookup, mean_one_density, nearest_node
from socialfg.types import GridSpec, TieModel

R_EDGES = np.arange(0.0, 5.0001, 0.25)
T_EDGES = np.linspace(-np.pi, np.pi, 37)


def _ahead_model() -> TieModel:
    """Strong mass in the bins around 1 m straight ahead; absent uniform."""
    strong = np.zeros((20, 36))
    strong[3:5, 17:19] = 1.0  # r in [0.75, 1.25), theta in [-10, 10) deg
    area = TieModel(R_EDGES, T_EDGES, strong.copy(), strong.copy()).bin_areas()
    strong /= (strong * area).sum()
    absent = np.full((20, 36), 1.0 / (np.pi * 25.0))
    return TieModel(R_EDGES, T_EDGES, strong, absent)


def test_peak_is_one_metre_ahead_in_the_world_frame():
    lk = TieLookup(_ahead_model(), cells_per_m=16, sensor_sigma_m=0.1)
    xs, ys = np.meshgrid(np.linspace(0, 4, 81), np.linspace(1, 6, 101))
    pts = np.stack([xs.ravel(), ys.ravel()], axis=1)
    vals = lk.log_values("strong", np.array([2.0, 3.0]), np.pi / 2, pts)
    best = pts[np.argmax(vals)]
    assert np.hypot(*(best - [2.0, 4.0])) < 0.15
    assert vals.max() > 3.0  # a concentrated bin is strong positive evidence


def test_padding_outside_r_max_is_log_one():
    lk = TieLookup(_ahead_model(), cells_per_m=16, sensor_sigma_m=0.1)
    far = np.array([[2.0 + 5.3, 3.0], [2.0, 3.0 - 6.0], [30.0, 30.0]])
    for kind in ("strong", "absent"):
        np.testing.assert_array_equal(lk.log_values(kind, np.array([2.0, 3.0]), 0.3, far), 0.0)


def test_uniform_absent_map_is_no_information():
    lk = TieLookup(_ahead_model(), cells_per_m=16, sensor_sigma_m=0.1)
    pts = np.array([[0.5, 0.5], [-3.0, 1.0], [2.0, -2.0]])
    np.testing.assert_allclose(lk.log_values("absent", np.zeros(2), 0.0, pts), 0.0, atol=1e-12)


def test_mean_one_before_filtering():
    m = _ahead_model()
    area = m.bin_areas()
    for kind in ("strong", "absent"):
        d = mean_one_density(m, kind)
        assert (d * area).sum() / area.sum() == pytest.approx(1.0)
    # and on the unfiltered raster: area-weighted mean of exp(raster) over the disk ~ 1
    lk = TieLookup(m, cells_per_m=32, sensor_sigma_m=0.0)
    c = (np.arange(2 * lk.n + 1) - lk.n) / lk.cells_per_m
    gx, gy = np.meshgrid(c, c)
    disk = np.hypot(gx, gy) < 5.0
    lin = np.exp(lk.raster("strong"))
    lin = np.where(lin <= LOG_FLOOR * 1.0001, 0.0, lin)  # undo the floor on empty bins
    assert lin[disk].mean() == pytest.approx(1.0, rel=0.03)


def test_empty_bins_are_floored_not_minus_infinity():
    lk = TieLookup(_ahead_model(), cells_per_m=16, sensor_sigma_m=0.1)
    v = lk.log_values("strong", np.zeros(2), 0.0, np.array([[-2.0, 0.0]]))
    assert v[0] == pytest.approx(np.log(LOG_FLOOR))


def test_grid_disk_values_match_point_lookups():
    lk = TieLookup(_ahead_model(), cells_per_m=16, sensor_sigma_m=0.1)
    grid = GridSpec.around(np.zeros(2), half_size_m=8, cells_per_m=8)
    pos = np.array([[0.37, -1.2], [7.9, 3.0], [-9.0, 0.0]])
    head = np.array([0.4, -2.0, 1.0])
    iy, ix, ls, la = lk.grid_disk_values(grid, pos, head)
    off = lk.disk_offsets(grid.cells_per_m)
    for i in range(len(pos)):
        cells = np.stack([grid.origin[0] + (ix[i] + off[:, 1] + 0.5) / 8, grid.origin[1] + (iy[i] + off[:, 0] + 0.5) / 8], 1)
        ref = lk.log_values("strong", pos[i], head[i], cells)
        # nearest-node lookups: equal except at rounding ties of the two formulas
        assert np.mean(np.isclose(ls[i], ref, atol=1e-9)) > 0.999
        r = np.hypot(*to_local(cells, pos[i], head[i]).T)
        assert np.all(ls[i][r > lk.support_m] == 0.0)


def test_centered_box_matches_grid_lookup_on_a_cell_centre():
    lk = TieLookup(_ahead_model(), cells_per_m=16, sensor_sigma_m=0.1)
    grid = GridSpec.around(np.zeros(2), half_size_m=8, cells_per_m=8)
    pos = grid.origin + (np.array([[60, 70]]) + 0.5) / 8
    iy, ix, ls, la = lk.grid_disk_values(grid, pos, np.array([0.7]))
    box = lk.centered_box(8, 0.7)
    m = (box.shape[1] - 1) // 2
    off = lk.disk_offsets(8)
    np.testing.assert_array_equal(box[0, off[:, 0] + m, off[:, 1] + m], ls[0])
    np.testing.assert_array_equal(box[1, off[:, 0] + m, off[:, 1] + m], la[0])


def test_bad_kind_raises():
    lk = TieLookup(_ahead_model(), cells_per_m=8, sensor_sigma_m=0.1)
    with pytest.raises(InputError):
        lk.log_values("weak", np.zeros(2), 0.0, np.zeros((1, 2)))


def test_direction_free_raster_depends_on_distance_only():
    """An agent with no heading (NaN) reads the angular average of the histogram: the same value at
    every bearing for one distance, exactly so under quarter turns and mirror images."""
    lk = TieLookup(_ahead_model(), cells_per_m=16, sensor_sigma_m=0.1)
    for kind in ("strong", "absent"):
        iso = lk.raster(kind, directed=False)
        np.testing.assert_allclose(iso, np.rot90(iso), rtol=0, atol=1e-12)
        np.testing.assert_allclose(iso, iso.T, rtol=0, atol=1e-12)
    ang = np.linspace(-np.pi, np.pi, 73)
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=1) * 1.0 + [2.0, 3.0]
    vals = lk.log_values("strong", np.array([2.0, 3.0]), np.nan, ring)
    assert np.ptp(vals) < 0.05 * abs(vals.mean())  # nearest raster nodes differ by < 1/32 m
    # The mass 1 m ahead (2 of 36 bins) spread over the ring: weaker than ahead, above nothing.
    ahead = lk.log_values("strong", np.array([2.0, 3.0]), 0.0, ring[36:37])
    assert 0.0 < vals.mean() < ahead[0]


def test_direction_free_lookups_agree_across_paths():
    """Grid disks, centred boxes and point lookups give the same direction-free values, and an
    agent with a heading beside one without keeps its own (directed) values."""
    lk = TieLookup(_ahead_model(), cells_per_m=16, sensor_sigma_m=0.1)
    grid = GridSpec.around(np.zeros(2), half_size_m=8, cells_per_m=8)
    pos = np.array([grid.origin + (np.array([60, 70]) + 0.5) / 8, [1.3, -0.7]])  # the first on a cell centre
    head = np.array([np.nan, 0.4])
    iy, ix, ls, la = lk.grid_disk_values(grid, pos, head)
    off = lk.disk_offsets(8)
    for i in range(2):
        cells = np.stack([grid.origin[0] + (ix[i] + off[:, 1] + 0.5) / 8,
                          grid.origin[1] + (iy[i] + off[:, 0] + 0.5) / 8], 1)
        for kind, got in (("strong", ls[i]), ("absent", la[i])):
            ref = lk.log_values(kind, pos[i], head[i], cells)
            assert np.mean(np.isclose(got, ref, atol=1e-9)) > 0.999
        if i == 0:  # the direction-free map is not the directed one at heading 0
            assert not np.allclose(ls[0], lk.log_values("strong", pos[0], 0.0, cells))
    box = lk.centered_box(8, np.nan)
    m = lk.box_radius(8)
    np.testing.assert_array_equal(box[0, off[:, 0] + m, off[:, 1] + m], ls[0])
    np.testing.assert_array_equal(box[1, off[:, 0] + m, off[:, 1] + m], la[0])
    assert lk.centered_box(8, float("nan")) is box  # one cache entry for "no heading"


def test_nearest_node_rounds_half_way_points_like_their_mirror_images_and_ignores_rounding_noise():
    """Half-way points go to the even node, so a and -a take mirrored nodes; a point a rounding
    error off half-way (either side) takes the same node as the half-way point itself; generic
    points take the nearest node (the old floor(a + 0.5))."""
    half = np.array([-2.5, -1.5, -0.5, 0.5, 1.5, 2.5, 30.5])
    np.testing.assert_array_equal(nearest_node(half.copy()), [-2.0, -2.0, 0.0, 0.0, 2.0, 2.0, 30.0])
    np.testing.assert_array_equal(nearest_node(-half), -nearest_node(half.copy()))
    eps = np.array([5e-15, -5e-15, 1e-12, -1e-12])
    for h in (1.5, -1.5, 30.5):
        np.testing.assert_array_equal(nearest_node(h + eps), nearest_node(np.full(4, h)))
    generic = np.random.default_rng(0).uniform(-40, 40, 1000)
    np.testing.assert_array_equal(nearest_node(generic.copy()), np.floor(generic + 0.5))
