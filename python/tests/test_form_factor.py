"""View factors through Python (crates/radiosity/src/form_factor): analytic answers,
reciprocity, closure, sparse = dense, and the CLI's numbers to the bit."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

import radiosity as rs

from conftest import box_arrays, quad


def parallel_squares(d: float) -> float:
    """Howell C-11: directly opposed unit squares a distance d apart."""
    x = y = 1.0 / d
    a = math.log(math.sqrt((1 + x * x) * (1 + y * y) / (1 + x * x + y * y)))
    b = x * math.sqrt(1 + y * y) * math.atan(x / math.sqrt(1 + y * y))
    c = y * math.sqrt(1 + x * x) * math.atan(y / math.sqrt(1 + x * x))
    return 2 / (math.pi * x * y) * (a + b + c - x * math.atan(x) - y * math.atan(y))


def perpendicular_squares() -> float:
    """Howell C-14: unit squares sharing an edge at a right angle: 0.20004."""
    w = h = 1.0
    a = h * h + w * w
    t1 = w * math.atan(1 / w) + h * math.atan(1 / h) - math.sqrt(a) * math.atan(1 / math.sqrt(a))
    t2 = ((1 + w * w) * (1 + h * h) / (1 + a)) * (
        (w * w * (1 + a) / ((1 + w * w) * a)) ** (w * w)
    ) * ((h * h * (1 + a) / ((1 + h * h) * a)) ** (h * h))
    return (t1 + 0.25 * math.log(t2)) / (math.pi * w)


@pytest.mark.parametrize("method", rs.FORM_FACTORS)
@pytest.mark.parametrize("d", [0.5, 1.0, 2.0])
def test_parallel_plates_are_analytic(method: str, d: float) -> None:
    v = np.array(quad(0, 1, 0, 1, 0, True) + quad(0, 1, 0, 1, d, False))
    scene = rs.Scene.from_arrays(v, [[0, 1, 2, 3], [4, 5, 6, 7]], objects=["a", "b"])
    want = parallel_squares(d)
    if method == "hemicube":
        # One hemicube per element at its centre: the plates must be meshed finely.
        f = rs.view_factors(scene, method, group_by="object", max_edge=0.1, hemicube_res=256)
        tol = 0.02 * want
    else:
        f = rs.view_factors(scene, method, group_by="object", elements=2)
        tol = 2e-6
    assert f.names == ["a", "b"]
    assert abs(f.matrix[0, 1] - want) < tol, (f.matrix[0, 1], want)
    assert abs(f.matrix[1, 0] - want) < tol


def test_perpendicular_plates_are_analytic() -> None:
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1]], float)
    # Floor z = 0 facing +z; wall y = 0 facing +y.
    scene = rs.Scene.from_arrays(v, [[0, 1, 2, 3], [0, 4, 5, 1]])
    mesh = scene.mesh()
    F = rs.view_factors(mesh)
    assert F.shape == (2, 2) and F.dtype == np.float64
    assert abs(F[0, 1] - perpendicular_squares()) < 2e-6


def test_closed_box_rows_sum_to_one_and_are_reciprocal() -> None:
    p, faces, names = box_arrays()
    mesh = rs.Scene.from_arrays(p, faces, objects=names).mesh(elements=150)
    F = rs.view_factors(mesh)
    a = mesh.areas
    np.testing.assert_allclose(F.sum(axis=1), 1.0, atol=2e-5)
    np.testing.assert_allclose(a[:, None] * F, (a[:, None] * F).T, rtol=1e-5, atol=1e-9)
    assert F.flags.owndata and F.flags.c_contiguous


@pytest.mark.parametrize("method", rs.FORM_FACTORS)
def test_sparse_and_dense_agree(cornell: rs.Scene, method: str) -> None:
    mesh = cornell.mesh(elements=300)
    dense = rs.view_factors(mesh, method, hemicube_res=32)
    for min_factor in [0.0, 1e-3]:
        sp = rs.view_factors(mesh, method, sparse=True, min_factor=min_factor, hemicube_res=32)
        assert sp.shape == dense.shape
        want = np.where(dense > min_factor, dense, 0.0)
        np.testing.assert_array_equal(sp.toarray(), want)
        assert sp.nnz == np.count_nonzero(want)


def test_element_factors_equal_the_cli(cli: Callable[..., None], tmp_path: Path) -> None:
    out = tmp_path / "F.npy"
    cli("view-factors", "cornell", "--group-by", "element", "--max-edge", "200", "-q", "-o",
        str(out))
    want = np.load(out)
    got = rs.view_factors(rs.load("cornell"), group_by="element", max_edge=200.0)
    assert got.shape == want.shape
    np.testing.assert_array_equal(got, want)


def test_object_factors_equal_the_cli(cli: Callable[..., None], tmp_path: Path) -> None:
    out = tmp_path / "f.json"
    cli("view-factors", "cornell", "--max-elements", "400", "-q", "-o", str(out))
    want = json.loads(out.read_text())
    got = rs.view_factors(rs.load("cornell"), max_elements=400)
    assert got.names == want["names"]
    np.testing.assert_array_equal(got.areas, np.array(want["areas"]))
    np.testing.assert_array_equal(got.matrix, np.array(want["matrix"]))
