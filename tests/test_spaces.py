"""Design spaces: decoding conventions, binning, clipping and round trips (no physics)."""

import numpy as np
import pytest

from hmenv.design import Design
from hmenv.materials import MATRIX_SHEAR_MODULUS, graded_shear_modulus
from hmenv.spaces import (
    Continuous,
    DesignSpace,
    Discrete,
    FieldAlong,
    FixedField,
    Free3D,
    FreeField,
    Hybrid,
    Polar,
    bin_index,
)

TABLE2_VALUES = (-114e3, -76e3, -38e3, 0.0, 38e3, 76e3, 114e3)
SPACES = {
    "continuous-graded": DesignSpace(20, 10, Continuous(0, 114e3), [(0, 0, 0.01)], graded=True),
    "discrete": DesignSpace(20, 10, Discrete(TABLE2_VALUES), [(0, 0, 0.02)]),
    "hybrid-two-fields": DesignSpace(20, 10, Hybrid(), [FieldAlong(0, 0.03), FieldAlong(-0.03, 0)]),
    "free3d-uneven": DesignSpace(20, 7, Free3D(114e3), [FreeField(0.05), FreeField(0.1)]),
}


def _population(space, n=64, seed=0):
    """Random vectors, some beyond [-1, 1], plus the corners."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1.3, 1.3, (n, space.dimension))
    return np.concatenate([x, -np.ones((1, space.dimension)), np.ones((1, space.dimension))])


@pytest.mark.parametrize("name", SPACES)
def test_round_trip(name):
    space = SPACES[name]
    for d in space.decode_batch(_population(space)):
        again = space.decode(space.encode(d))
        np.testing.assert_allclose(again.magnetization, d.magnetization, rtol=0, atol=1e-9)
        np.testing.assert_allclose(again.fields, d.fields, rtol=0, atol=1e-15)
        if d.shear_modulus is None:
            assert again.shear_modulus is None
        else:
            np.testing.assert_allclose(again.shear_modulus, d.shear_modulus, rtol=1e-12)


@pytest.mark.parametrize("name", SPACES)
def test_set_coordinates_encode_to_bin_centres_exactly(name):
    space = SPACES[name]
    lv = space.levels
    for d in space.decode_batch(_population(space, n=16)):
        u = space.encode(d)
        k = lv[lv > 0]
        np.testing.assert_array_equal(u[lv > 0], -1.0 + (2.0 * bin_index(u[lv > 0], k) + 1) / k)
        assert np.all((u >= -1) & (u <= 1))


@pytest.mark.parametrize("name", SPACES)
def test_one_design_decodes_as_its_batch_and_a_clipped_vector_as_it_is(name):
    """decode (one vector), decode_arrays (a batch) and decode_clipped (a batch that clip has
    made) give the same designs, to the bit, with vectors beyond [-1, 1] among them."""
    space = SPACES[name]
    u = _population(space, n=8, seed=3)
    mag, fields, g = space.decode_arrays(u)
    clipped = space.decode_clipped(space.clip(u, batched=True))
    for want, got in zip((mag, fields, g), clipped, strict=True):
        np.testing.assert_array_equal(got, want)
    for i, row in enumerate(u):
        one = space.decode(row)
        np.testing.assert_array_equal(one.magnetization, mag[i])
        np.testing.assert_array_equal(one.fields, fields[i])
        if g is not None:
            np.testing.assert_array_equal(one.shear_modulus, g[i])


@pytest.mark.parametrize("k", [1, 4, 7])
def test_bin_boundaries(k):
    edges = -1.0 + 2.0 * np.arange(1, k) / k
    np.testing.assert_array_equal(bin_index(edges - 1e-9, k), np.arange(k - 1))
    np.testing.assert_array_equal(bin_index(edges + 1e-9, k), np.arange(1, k))
    assert bin_index(-1.0, k) == 0 and bin_index(1.0, k) == k - 1
    centres = -1.0 + (2.0 * np.arange(k) + 1) / k
    np.testing.assert_array_equal(bin_index(centres, k), np.arange(k))


def test_discrete_decodes_table2_values_by_bin():
    space = SPACES["discrete"]
    centres = -1.0 + (2.0 * np.arange(7) + 1) / 7
    x = np.repeat(centres[:, None], 10, axis=1)  # design j: every segment in bin j
    mag, _, g = space.decode_arrays(x)
    np.testing.assert_array_equal(mag[:, 0, 0], TABLE2_VALUES)
    assert np.all(mag[..., 1:] == 0) and g is None
    assert space.levels.tolist() == [7] * 10


def test_hybrid_convention_and_layout():
    space = SPACES["hybrid-two-fields"]
    assert space.dimension == 22
    assert space.levels.tolist() == [4, 0] * 10 + [0, 0]
    assert space.labels[:2] == ("seg0.|M|", "seg0.theta") and space.labels[-1] == "B1.B"
    x = np.zeros(22)
    x[0::2][:10] = 1.0  # |M| = 114 kA/m (last bin)
    x[1:20:2] = -0.5  # theta = 90 deg: along +z
    x[20], x[21] = 1.0, -1.0  # B1 = +30 mT, B2 = -30 mT along z
    d = space.decode(x)
    np.testing.assert_allclose(d.magnetization, np.tile([0, 0, 114e3], (20, 1)), atol=1e-9)
    np.testing.assert_allclose(d.fields, [[0, 0, 0.03], [0, 0, -0.03]])


def test_segments_map_consecutive_elements():
    space = SPACES["hybrid-two-fields"]
    assert space.segments == (2,) * 10
    assert space.element_segment().tolist() == np.repeat(np.arange(10), 2).tolist()
    x = np.random.default_rng(1).uniform(-1, 1, 22)
    m = space.decode(x).magnetization
    np.testing.assert_array_equal(m[0::2], m[1::2])
    assert SPACES["free3d-uneven"].segments == (3, 3, 3, 3, 3, 3, 2)
    assert DesignSpace(5, [1, 4], Hybrid(), [(0, 0, 0.01)]).segments == (1, 4)
    with pytest.raises(ValueError, match="segments"):
        DesignSpace(5, [2, 2], Hybrid(), [(0, 0, 0.01)])
    with pytest.raises(ValueError, match="segments"):
        DesignSpace(5, 6, Hybrid(), [(0, 0, 0.01)])


def test_graded_material_follows_each_elements_magnetization():
    space = SPACES["continuous-graded"]
    x = np.linspace(-1, 1, 10)
    d = space.decode(x)
    mag = np.repeat(np.linspace(0, 114e3, 10), 2)
    np.testing.assert_allclose(d.magnetization[:, 0], mag)
    np.testing.assert_allclose(d.shear_modulus, graded_shear_modulus(mag))
    assert d.shear_modulus[0] == pytest.approx(MATRIX_SHEAR_MODULUS)
    with pytest.raises(ValueError, match="graded"):
        DesignSpace(20, 10, Continuous(0, 200e3), [(0, 0, 0.01)], graded=True)


def test_free3d_contains_the_planar_convention():
    space = DesignSpace(2, 2, Free3D(114e3), [FreeField(0.05)])
    theta = np.array([0.3, 2.0])
    u = np.array([1.0, theta[0] / np.pi - 1, 0.0, 1.0, theta[1] / np.pi - 1, 0.0, 1.0, -0.5, 0.0])
    d = space.decode(u)
    np.testing.assert_allclose(
        d.magnetization, 114e3 * np.stack([np.cos(theta), 0 * theta, np.sin(theta)], 1), atol=1e-9
    )
    np.testing.assert_allclose(d.fields, [[0, 0, 0.05]], atol=1e-15)
    pole = space.decode(np.array([0.0, 0.3, 1.0, -1.0, 0.0, 0.0, 0.0, 0.7, -1.0]))
    np.testing.assert_allclose(pole.magnetization[0], [0, 57e3, 0], atol=1e-9)
    np.testing.assert_allclose(pole.fields[0], [0, -0.025, 0], atol=1e-15)


def test_clipping_and_invalid_input():
    space = SPACES["hybrid-two-fields"]
    rng = np.random.default_rng(2)
    x = rng.uniform(-1, 1, (50, 22))
    wild = x.copy()
    wild[x > 0.5] = np.inf
    wild[x < -0.5] = -1e308
    clipped = np.clip(np.where(x > 0.5, 1.0, np.where(x < -0.5, -1.0, x)), -1, 1)
    for a, b in zip(space.decode_batch(wild), space.decode_batch(clipped), strict=True):
        np.testing.assert_array_equal(a.magnetization, b.magnetization)
        np.testing.assert_array_equal(a.fields, b.fields)
    bad = x[0].copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="action: contains NaN"):
        space.clip(bad, "action")
    with pytest.raises(ValueError, match=r"action: expected shape \(22,\)"):
        space.clip(x[:2], "action")
    with pytest.raises(ValueError, match=r"u: expected shape \(n, 22\)"):
        space.decode_batch(x[0])
    with pytest.raises(ValueError, match="u: expected numbers, got text"):
        space.decode(["a"] * 22)


def test_encode_projects_foreign_designs():
    space = DesignSpace(4, 2, Discrete(TABLE2_VALUES), [FixedField((0, 0, 0.02))])
    m = np.zeros((4, 3))
    m[:, 0] = [30e3, 50e3, -200e3, 0.0]  # segment means 40 and -100 kA/m
    u = space.encode(Design(m, [[0.0, 0.0, 0.5]]))
    assert u.shape == (2,)
    np.testing.assert_array_equal(space.decode(u).magnetization[:, 0], [38e3, 38e3, -114e3, -114e3])
    np.testing.assert_array_equal(space.decode(u).fields, [[0, 0, 0.02]])  # fixed: not designed
    with pytest.raises(ValueError, match="design"):
        space.encode(Design(np.zeros((5, 3)), [[0, 0, 0.02]]))


def test_invalid_specs():
    with pytest.raises(ValueError, match="fields"):
        DesignSpace(20, 10, Hybrid(), [])
    with pytest.raises(ValueError, match="bounds"):
        FieldAlong(0.03, 0.0)
    with pytest.raises(ValueError, match="direction"):
        FieldAlong(0.0, 0.03, (0, 0, 0))
    with pytest.raises(ValueError, match="magnitudes"):
        Hybrid((-1.0, 2.0))
    with pytest.raises(ValueError, match="magnetization"):
        DesignSpace(20, 10, "hybrid", [(0, 0, 0.01)])
    assert Discrete((3.0, 1.0, 3.0)).values == (1.0, 3.0)


@pytest.mark.parametrize(
    "spec, line",
    [
        (Continuous(-38e3, 114e3, (0, 0, -1)), "continuous M in [-38, 114] kA/m along (0, 0, -1)"),
        (Discrete((38e3, -114e3, 0)), "discrete M in {-114, 0, 38} kA/m along (1, 0, 0)"),
        (Hybrid(), "hybrid |M| in {0, 38, 76, 114} kA/m, θᴹ in [0°, 360°) in x-z"),
        (Polar(76e3), "|M| in [0, 76] kA/m, θᴹ in [0°, 360°) in x-z"),
        (Free3D(), "free 3-D |M| in [0, 114] kA/m, any direction"),
        (FixedField((0.03, 0, -0.0)), "fixed (30, 0, 0) mT"),
        (FieldAlong(-0.03, 0.0), "B in [-30, 0] mT along (0, 0, 1)"),
        (FreeField(0.1), "|B| in [0, 100] mT, any direction"),
    ],
)
def test_each_domain_and_field_spec_describes_itself_in_ka_m_and_mt(spec, line):
    assert spec.describe() == line
