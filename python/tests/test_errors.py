"""Errors (crates/radiosity/src/error.rs -> radiosity.errors): every core error arrives as its
documented exception, with the CLI's message."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import radiosity as rs


def test_unknown_scene_lists_the_builtins() -> None:
    with pytest.raises(rs.UnknownSceneError) as e:
        rs.load("no-such-scene")
    assert e.value.valid == rs.SCENES and e.value.name == "no-such-scene"
    assert isinstance(e.value, rs.SceneError) and isinstance(e.value, ValueError)


def test_parse_error_has_file_and_line(tmp_path: Path) -> None:
    obj = tmp_path / "bad.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 7\n")
    with pytest.raises(rs.SceneError) as e:
        rs.load(obj)
    assert e.value.file.endswith("bad.obj") and e.value.line == 4
    assert str(e.value).startswith(f"{e.value.file}:4:")


def test_unsupported_format(tmp_path: Path) -> None:
    f = tmp_path / "scene.xyz"
    f.write_text("")
    with pytest.raises(rs.SceneError, match="unsupported scene format"):
        rs.load(f)


@pytest.mark.parametrize(
    "kwargs,kind",
    [
        ({"solver": "newton"}, "solver"),
        ({"form_factors": "raytrace"}, "form-factor method"),
        ({"quality": "ultra"}, "quality"),
        ({"hemicube_raster": "pixels"}, "hemicube raster"),
    ],
)
def test_unknown_names_list_the_valid_ones(
    cornell: rs.Scene, kwargs: dict[str, str], kind: str
) -> None:
    with pytest.raises(rs.UnknownNameError) as e:
        rs.solve(cornell, **kwargs)  # type: ignore[arg-type]
    assert e.value.kind == kind and e.value.valid
    assert f"unknown {kind} '{list(kwargs.values())[0]}'; valid: " in str(e.value)
    if kind == "solver":
        assert e.value.valid == rs.SOLVERS
    if kind == "form-factor method":
        assert e.value.valid == rs.FORM_FACTORS


def test_render_and_image_names(cornell: rs.Scene, tmp_path: Path) -> None:
    sol = rs.solve(cornell, quality="preview", elements=100)
    with pytest.raises(rs.UnknownNameError, match="shading"):
        sol.render(8, 8, shading="phong")
    with pytest.raises(rs.UnknownNameError, match="direct light"):
        sol.render(8, 8, direct="both")
    img = np.zeros((4, 4, 3))
    with pytest.raises(rs.UnknownNameError, match="tone map 'filmic'"):
        rs.save_image(img, tmp_path / "x.png", tonemap="filmic")
    with pytest.raises(rs.Error, match="png, exr, hdr, pfm"):
        rs.save_image(img, tmp_path / "x.bmp")
    with pytest.raises(rs.InvalidArgumentError, match="unsupported mesh format"):
        sol.export(tmp_path / "x.obj")


def test_too_large_matrix(cornell: rs.Scene) -> None:
    with pytest.raises(rs.TooLargeError, match="above the limit") as e:
        rs.view_factors(cornell.mesh(elements=2000), memory_limit_mib=1)
    assert isinstance(e.value, MemoryError)


def test_unwritable_output_is_an_os_error(tmp_path: Path) -> None:
    target = tmp_path / "missing-dir" / "x.pfm"
    with pytest.raises(rs.OutputError) as e:
        rs.save_image(np.zeros((2, 2, 3)), target)
    assert isinstance(e.value, OSError) and e.value.path == str(target)
    assert not target.parent.exists()


def test_bad_arguments_are_value_errors(cornell: rs.Scene) -> None:
    with pytest.raises(ValueError, match="max edge must be a positive length"):
        cornell.mesh(max_edge=-1.0)
    with pytest.raises(ValueError, match="rays must be at least 1"):
        rs.solve(cornell, visibility_rays=0)
    with pytest.raises(ValueError, match="target: expected a Scene or a Mesh"):
        rs.solve("cornell")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="fov"):
        rs.Camera((0, 0, 0), (0, 0, 1), fov=0.0)
