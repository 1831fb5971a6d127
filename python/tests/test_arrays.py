"""numpy conversions (crates/radiosity-py/src/arrays.rs): any float dtype and memory order in,
converted once; wrong shapes and NaN raise ValueError naming the argument; outputs own their
memory."""

from __future__ import annotations

import numpy as np
import pytest

import radiosity as rs

from conftest import box_arrays


@pytest.mark.parametrize("dtype", [np.float16, np.float32, np.float64, np.int32, np.int64])
@pytest.mark.parametrize("order", ["C", "F"])
def test_any_dtype_and_order_gives_the_same_scene(dtype: type, order: str) -> None:
    p, faces, names = box_arrays(2.0)
    want = rs.Scene.from_arrays(p, faces).mesh(max_edge=0.5)
    v = np.asarray(p, dtype=dtype, order=order)  # type: ignore[call-overload]
    f = np.asarray(faces, dtype=np.int32, order=order)  # type: ignore[call-overload]
    got = rs.Scene.from_arrays(v, f).mesh(max_edge=0.5)
    np.testing.assert_array_equal(got.centroids, want.centroids)
    np.testing.assert_array_equal(got.areas, want.areas)


def test_strided_views_and_lists_are_accepted() -> None:
    p, faces, _ = box_arrays()
    wide = np.zeros((8, 6))
    wide[:, ::2] = p
    a = rs.Scene.from_arrays(wide[:, ::2], faces.tolist())
    b = rs.Scene.from_arrays(p.tolist(), faces)
    assert a.total_area == b.total_area == 6.0


def test_outputs_own_their_memory(cornell: rs.Scene) -> None:
    mesh = cornell.mesh(elements=100)
    for a in [mesh.centroids, mesh.normals, mesh.areas, mesh.object_ids, mesh.elements,
              mesh.vertices, mesh.rho]:
        assert a.flags.owndata and a.flags.writeable and a.flags.c_contiguous
    c = mesh.centroids
    c[:] = 0  # a copy: the mesh is unchanged
    assert np.any(mesh.centroids != 0)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"vertices": np.zeros((8, 2))}, r"vertices: expected an array of shape \(n, 3\)"),
        ({"vertices": np.zeros(24)}, r"vertices: expected an array of shape \(n, 3\)"),
        ({"faces": np.zeros((6, 4))}, r"faces: expected an integer array"),
        ({"faces": np.array([0, 1, 2])}, r"faces: expected an array of shape \(n, m\)"),
        ({"faces": np.array([[0, 1, 99, 3]])}, r"faces\[0, 2\]: vertex index 99 out of range"),
        ({"rho": np.full((6, 2), 0.5)}, r"rho: expected a number or an array of shape"),
        ({"rho": 1.0}, r"rho\[0\]: each channel must be in \[0, 1\)"),
        ({"rho": np.nan}, r"rho\[0\]: not finite"),
        ({"emission": -1.0}, r"emission\[0\]"),
        ({"objects": [0, 1]}, r"objects: expected an array of shape \(6,\)"),
    ],
)
def test_bad_arrays_name_the_argument(kwargs: dict[str, object], match: str) -> None:
    p, faces, _ = box_arrays()
    args: dict[str, object] = {"vertices": p, "faces": faces}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match) as e:
        rs.Scene.from_arrays(**args)  # type: ignore[arg-type]
    assert isinstance(e.value, rs.InvalidArgumentError)


def test_nan_vertex_is_named() -> None:
    p, faces, _ = box_arrays()
    p[3, 1] = np.nan
    with pytest.raises(rs.InvalidArgumentError, match=r"vertices\[3\]: not finite"):
        rs.Scene.from_arrays(p, faces)


def test_bad_rays_name_the_argument(cornell: rs.Scene) -> None:
    o = np.zeros((4, 3))
    d = np.ones((4, 3))
    with pytest.raises(ValueError, match=r"origins: expected an array of shape \(n, 3\)"):
        cornell.occluded(o[:, :2], d)
    with pytest.raises(ValueError, match=r"directions: expected an array of shape \(4, 3\)"):
        cornell.occluded(o, d[:3])
    with pytest.raises(ValueError, match=r"tmax: expected an array of shape \(4,\)"):
        cornell.occluded(o, d, np.ones(5))
    bad = d.copy()
    bad[2, 0] = np.inf
    with pytest.raises(ValueError, match=r"directions\[2\]: not finite"):
        cornell.occluded(o, bad)
    with pytest.raises(ValueError, match="tmax: not a number"):
        cornell.occluded(o, d, float("nan"))
