"""Solving through Python (crates/radiosity/src/solve, pipeline): the furnace for every solver,
an analytic two-plate exchange, and per-object radiosity identical to `radiosity solve`."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

import radiosity as rs

from conftest import box_arrays

FORM_FACTOR_SOLVERS = ["direct", "jacobi", "gauss-seidel", "southwell"]


@pytest.mark.parametrize("solver", FORM_FACTOR_SOLVERS)
def test_furnace(solver: str) -> None:
    # A closed box, rho = 0.5 and L_e = 1 everywhere: B = pi L_e / (1 - rho) = 2 pi.
    p, faces, names = box_arrays()
    scene = rs.Scene.from_arrays(p, faces, rho=0.5, emission=1.0, objects=names)
    sol = rs.solve(scene, solver=solver, max_edge=0.34, tolerance=1e-10, max_iterations=5000)
    want = math.pi / 0.5
    assert sol.converged
    np.testing.assert_allclose(sol.b, want, rtol=1e-4)
    assert set(sol.objects) == set(names)
    for v in sol.objects.values():
        np.testing.assert_allclose(v, want, rtol=1e-4)
    assert sol.b.shape == (len(sol.mesh), 3) and sol.b.flags.owndata


@pytest.mark.parametrize("solver", ["mc-shooting", "mc-gathering"])
def test_monte_carlo_furnace_is_within_its_estimated_error(solver: str) -> None:
    p, faces, names = box_arrays()
    scene = rs.Scene.from_arrays(p, faces, rho=0.5, emission=1.0, objects=names)
    sol = rs.solve(scene, solver=solver, max_edge=0.2, tolerance=0.02)
    want = math.pi / 0.5
    err = float(np.sqrt(np.mean((sol.b - want) ** 2)) / want)  # equal areas
    st = sol.stats
    assert st["solver"] == solver and st["rays"] > 0 and st["rays_per_second"] > 0
    assert st["estimated_relative_error"] <= 0.02
    assert err <= st["estimated_relative_error"], (err, st["estimated_relative_error"])


def test_auto_solver_says_what_it_chose(cornell: rs.Scene) -> None:
    small = rs.solve(cornell, quality="preview")
    assert small.stats["auto_solver"] and small.stats["solver"] == "gauss-seidel"
    big = rs.solve(cornell, elements=8000, tolerance=0.1)
    assert big.stats["auto_solver"] and big.stats["solver"] == "mc-gathering"
    assert big.stats["estimated_relative_error"] <= 0.1


def test_coloured_furnace_channels_are_independent() -> None:
    p, faces, names = box_arrays(2.0)
    rho = np.array([0.2, 0.5, 0.8])
    sol = rs.solve(rs.Scene.from_arrays(p, faces, rho=rho, emission=[1.0, 0.5, 0.25]),
                   max_edge=0.7, tolerance=1e-10, max_iterations=5000)
    want = math.pi * np.array([1.0, 0.5, 0.25]) / (1 - rho)
    np.testing.assert_allclose(sol.b, np.broadcast_to(want, sol.b.shape), rtol=1e-4)


def test_history_and_stats() -> None:
    sol = rs.solve(rs.load("cornell"), quality="preview", solver="jacobi")
    assert len(sol.history) == sol.iterations == sol.stats["iterations"]
    assert sol.history[-1] == sol.residual <= 1e-4
    st = sol.stats
    assert st["elements"] == len(sol.mesh) and st["solver"] == "jacobi"
    assert st["timings_s"]["form_factors"] > 0 and st["shadow_rays"] > 0
    # Energy balance: emitted power = absorbed power (the scene is closed except the
    # front opening, so absorbed <= emitted).
    a = sol.exposed_areas
    e = sol.mesh.emitted_radiosity
    rho = sol.mesh.rho
    emitted = (a[:, None] * e).sum(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        irradiance = np.where(rho > 0, (sol.b - e) / rho, 0.0)
    absorbed = (a[:, None] * (1 - rho) * irradiance).sum(axis=0)
    assert np.all(absorbed <= emitted * (1 + 1e-6))
    assert np.all(absorbed > 0.3 * emitted)


@pytest.mark.parametrize(
    "args,kwargs",
    [
        ([], {}),
        (["--solver", "southwell", "--tolerance", "1e-5"], {"solver": "southwell", "tolerance": 1e-5}),
        (["--form-factors", "hemicube", "--hemicube-res", "64", "--elements", "600"],
         {"form_factors": "hemicube", "hemicube_res": 64, "elements": 600}),
        (["--visibility-rays", "3", "--seed", "5", "--solver", "direct"],
         {"visibility_rays": 3, "seed": 5, "solver": "direct"}),
        (["--solver", "mc-gathering", "--tolerance", "0.05", "--elements", "2000"],
         {"solver": "mc-gathering", "tolerance": 0.05, "elements": 2000}),
        (["--solver", "mc-shooting", "--rays", "200000", "--sampler", "random", "--seed", "3"],
         {"solver": "mc-shooting", "rays": 200000, "sampler": "random", "seed": 3}),
    ],
)
def test_per_object_radiosity_equals_the_cli(
    cli: Callable[..., None], tmp_path: Path, args: list[str], kwargs: dict[str, object]
) -> None:
    out = tmp_path / "solution.json"
    cli("solve", "cornell", "--quality", "preview", "-q", "-o", str(out), "--per-element", *args)
    want = json.loads(out.read_text())
    sol = rs.solve(rs.load("cornell"), quality="preview", **kwargs)  # type: ignore[arg-type]
    for o in want["objects"]:
        got = sol.objects[o["name"]]
        assert got.tolist() == o["radiosity"], o["name"]  # to the last bit
        assert sol.object_areas[o["name"]] == o["area"]
    b = np.array([e["radiosity"] for e in want["elements"]])
    np.testing.assert_array_equal(sol.b, b)
    assert sol.iterations == want["stats"]["iterations"]
    # JSON has no infinity: the CLI writes a Monte Carlo solver's first (unknown) error as null.
    hist = [math.inf if x is None else x for x in want["stats"]["residual_history"]]
    assert sol.history == hist


def test_solving_a_mesh_equals_solving_the_scene(cornell: rs.Scene) -> None:
    a = rs.solve(cornell, quality="preview")
    b = rs.solve(cornell.mesh(elements=1000), quality="preview")
    np.testing.assert_array_equal(a.b, b.b)


def test_hierarchical_solver_reports_its_links_and_agrees_with_exact(cornell: rs.Scene) -> None:
    exact = rs.solve(cornell, quality="preview", solver="direct")
    hr = rs.solve(cornell, quality="preview", solver="hierarchical")
    h = hr.stats["hierarchy"]
    assert hr.stats["solver"] == "hierarchical" and h["links"] > 0 and h["passes"] >= 2
    assert h["link_bytes"] > 0 and len(h["links_per_pass"]) == h["passes"]
    for name, want in exact.objects.items():
        if name != "light":
            got = hr.objects[name]
            # Per object within 3% (the reference also counts exposure at contact lines).
            assert np.all(np.abs(got - want) <= 0.03 * want), (name, got, want)
