"""Ray queries from numpy (crates/radiosity/src/visibility): occlusion against a known plate,
tmax per ray, float32 = float64 input, and the same answers as the solver's structure."""

from __future__ import annotations

import numpy as np

import radiosity as rs

from conftest import quad


def plate() -> rs.Scene:
    # The square [-1, 1]^2 at z = 0.
    return rs.Scene.from_arrays(np.array(quad(-1, 1, -1, 1, 0, True)), [[0, 1, 2, 3]])


def test_rays_hit_the_plate_exactly_where_it_is() -> None:
    rng = np.random.default_rng(1)
    n = 20000
    xy = rng.uniform(-2, 2, size=(n, 2))
    keep = np.all(np.abs(np.abs(xy) - 1) > 1e-4, axis=1)  # away from the edges
    xy = xy[keep]
    origins = np.column_stack([xy, np.full(len(xy), 1.0)])
    down = np.tile([0.0, 0.0, -2.0], (len(xy), 1))  # reaches z = -1 at t = 1
    hit = plate().occluded(origins, down)
    inside = np.all(np.abs(xy) < 1, axis=1)
    np.testing.assert_array_equal(hit, inside)
    assert hit.dtype == np.bool_ and hit.flags.owndata
    # Both sides block; segments that stop short do not reach it.
    np.testing.assert_array_equal(plate().occluded(origins * [1, 1, -1], -down), inside)
    short = plate().occluded(origins, down, tmax=0.49)
    assert not short.any()
    per_ray = np.where(np.arange(len(xy)) % 2 == 0, 0.49, 0.51)
    np.testing.assert_array_equal(plate().occluded(origins, down, per_ray),
                                  inside & (per_ray > 0.5))


def test_float32_and_float64_give_the_same_answers(cornell: rs.Scene) -> None:
    rng = np.random.default_rng(2)
    n = 50000
    o = rng.uniform(0, 550, size=(n, 3))
    d = rng.normal(size=(n, 3)) * 300
    a = cornell.occluded(o.astype(np.float32), d.astype(np.float32), tmax=1.0)
    b = cornell.occluded(o.astype(np.float32).astype(np.float64),
                         d.astype(np.float32).astype(np.float64))
    c = cornell.occluded(np.asfortranarray(o.astype(np.float32)), d.astype(np.float32)[:, :])
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)
    assert 0.05 < a.mean() < 0.95


def test_empty_batch(cornell: rs.Scene) -> None:
    out = cornell.occluded(np.zeros((0, 3)), np.zeros((0, 3)))
    assert out.shape == (0,)
