"""Scenes (crates/radiosity/src/scene, scene/arrays.rs) and meshes (mesh/) through Python."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import radiosity as rs

from conftest import box_arrays, quad


def test_builtin_cornell(cornell: rs.Scene) -> None:
    assert cornell.source == "cornell"
    assert "floor" in cornell.objects and "light" in cornell.objects
    assert cornell.camera is not None and cornell.camera.fov > 0
    lo, hi = cornell.bounds  # type: ignore[misc]
    assert all(a < b for a, b in zip(lo, hi))
    assert cornell.total_area > 0 and cornell.surfaces >= len(cornell.objects)


def test_from_arrays_areas_objects_and_materials() -> None:
    p, faces, names = box_arrays(2.0)
    scene = rs.Scene.from_arrays(p, faces, objects=names)
    assert scene.objects == names
    assert scene.surfaces == 6 and scene.total_area == pytest.approx(24.0, rel=1e-15)
    mesh = scene.mesh(max_edge=0.5)
    assert len(mesh) == 6 * 16
    assert mesh.areas.sum() == pytest.approx(24.0, rel=1e-12)
    # Every element of the box faces inwards: its normal points to the centre.
    to_centre = 1.0 - mesh.centroids
    assert np.all(np.einsum("ij,ij->i", mesh.normals, to_centre) > 0)
    assert mesh.object_names == names
    np.testing.assert_array_equal(np.bincount(mesh.object_ids), [16] * 6)
    np.testing.assert_array_equal(mesh.rho, 0.5)
    np.testing.assert_array_equal(mesh.emitted_radiosity, 0.0)


def test_from_arrays_mixed_polygons_with_padding() -> None:
    v = np.array(quad(0, 1, 0, 1, 0, True) + [[0.5, 0.5, 1.0]])
    faces = np.array([[0, 1, 2, 3], [0, 1, 4, -1]])
    scene = rs.Scene.from_arrays(v, faces, rho=[[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]],
                                 emission=[0.0, 2.0], objects=[0, 1], names=["plate", "lamp"])
    mesh = scene.mesh()
    assert len(mesh) == 2
    np.testing.assert_array_equal(mesh.elements[1, 3], -1)
    np.testing.assert_allclose(mesh.rho[1], [0.4, 0.5, 0.6])
    np.testing.assert_allclose(mesh.emitted_radiosity[1], 2.0 * np.pi)
    assert mesh.object_names == ["plate", "lamp"]


def test_mesh_sizes_follow_the_request(cornell: rs.Scene) -> None:
    coarse = cornell.mesh()
    assert len(coarse) == cornell.surfaces
    m = cornell.mesh(elements=1000)
    assert 800 <= len(m) <= 1200
    assert m.areas.sum() == pytest.approx(cornell.total_area, rel=1e-12)
    with pytest.raises(ValueError, match="not both"):
        cornell.mesh(elements=10, max_edge=0.1)


def test_obj_file_with_warnings(tmp_path: Path) -> None:
    obj = tmp_path / "plate.obj"
    obj.write_text("mtllib missing.mtl\no plate\nv 0 0 0\nv 1 0 0\nv 1 1 0\nusemtl grey\nf 1 2 3\n")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        scene = rs.load(obj)
    assert scene.objects == ["plate"]
    assert scene.total_area == pytest.approx(0.5)
    assert scene.warnings and any(issubclass(x.category, rs.RadiosityWarning) for x in w)
