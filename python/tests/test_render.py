"""Rendering and outputs through Python (crates/radiosity/src/render, io/): the same image and
the same PLY bytes as `radiosity render` / `radiosity export`, images round-trip."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
import pytest

import radiosity as rs


@pytest.mark.parametrize("direct", ["pixel", "mesh"])
def test_image_equals_the_cli(cli: Callable[..., None], tmp_path: Path, direct: str) -> None:
    out = tmp_path / "cli.pfm"
    cli("render", "cornell", "--quality", "preview", "--width", "48", "--height", "40",
        "--direct", direct, "-q", "-o", str(out))
    want = rs.read_image(out)
    sol = rs.solve(rs.load("cornell"), quality="preview")
    img = sol.render(width=48, height=40, direct=direct)
    assert img.shape == (40, 48, 3) and img.dtype == np.float32 and img.flags.owndata
    np.testing.assert_array_equal(img, want)


def test_camera_override_equals_the_cli(cli: Callable[..., None], tmp_path: Path) -> None:
    out = tmp_path / "cli.pfm"
    cli("render", "cornell", "--quality", "preview", "--width", "32", "--height", "32",
        "--camera-origin", "278,273,-500", "--camera-target", "278,273,0", "--fov", "50",
        "--shading", "flat", "--spp", "1", "-q", "-o", str(out))
    sol = rs.solve(rs.load("cornell"), quality="preview")
    cam = rs.Camera((278, 273, -500), (278, 273, 0), fov=50)
    img = sol.render(32, 32, camera=cam, shading="flat", spp=1)
    np.testing.assert_array_equal(img, rs.read_image(out))


@pytest.mark.parametrize("ext", ["ply", "glb"])
def test_export_equals_the_cli(cli: Callable[..., None], tmp_path: Path, ext: str) -> None:
    out = tmp_path / f"cli.{ext}"
    cli("export", "cornell", "--quality", "preview", "-q", "-o", str(out))
    mine = tmp_path / f"py.{ext}"
    rs.solve(rs.load("cornell"), quality="preview").export(mine)
    assert mine.read_bytes() == out.read_bytes()


@pytest.mark.parametrize("ext", ["pfm", "exr", "hdr", "png"])
def test_images_round_trip(tmp_path: Path, ext: str) -> None:
    rng = np.random.default_rng(0)
    img = rng.uniform(0.01, 0.9, size=(7, 5, 3)).astype(np.float32)
    path = tmp_path / f"x.{ext}"
    rs.save_image(img, path, exposure=0.0, tonemap="linear")
    back = rs.read_image(path)
    assert back.shape == img.shape
    tol = {"pfm": 0.0, "exr": 0.0, "hdr": 0.01, "png": 0.01}[ext]
    np.testing.assert_allclose(back, img, rtol=tol, atol=tol)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary left behind


def test_furnace_image_is_flat() -> None:
    from conftest import box_arrays

    p, faces, _ = box_arrays()
    sol = rs.solve(rs.Scene.from_arrays(p, faces, rho=0.5, emission=1.0), max_edge=0.5,
                   tolerance=1e-10)
    cam = rs.Camera((0.5, 0.5, 0.05), (0.5, 0.5, 1.0), fov=60)
    img = sol.render(16, 16, camera=cam, direct="mesh")
    # Radiance B / pi = L_e / (1 - rho) = 2 everywhere.
    np.testing.assert_allclose(img, 2.0, rtol=1e-4)
