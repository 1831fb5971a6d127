"""Shared fixtures: the CLI binary (for comparisons with `radiosity ...`) and small scenes."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path
from typing import Callable, Optional

import numpy as np
import numpy.typing as npt
import pytest

import radiosity as rs

ROOT = Path(__file__).resolve().parents[2]


def _cli_path() -> Optional[Path]:
    env = os.environ.get("RADIOSITY_CLI")
    if env:
        return Path(env)
    for profile in ("release", "debug"):
        p = ROOT / "target" / profile / "radiosity"
        if p.is_file():
            return p
    found = shutil.which("radiosity")
    return Path(found) if found else None


@pytest.fixture(scope="session")
def cli() -> Callable[..., None]:
    """Runs `radiosity ARGS...` (the binary from RADIOSITY_CLI or target/{release,debug})."""
    path = _cli_path()
    if path is None:
        pytest.skip("the radiosity CLI is not built (cargo build --release -p radiosity-cli)")

    def run(*args: str) -> None:
        subprocess.run([str(path), *args], check=True, capture_output=True)

    return run


def quad(x0: float, x1: float, y0: float, y1: float, z: float, up: bool) -> list[list[float]]:
    """The rectangle [x0, x1] x [y0, y1] at height z, facing +z (up) or -z."""
    v = [[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]]
    return v if up else v[::-1]


def box_arrays(
    size: float = 1.0,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64], list[str]]:
    """A closed cube [0, size]^3 with its six faces facing inwards."""
    s = size
    p = np.array(
        [[0, 0, 0], [s, 0, 0], [s, s, 0], [0, s, 0], [0, 0, s], [s, 0, s], [s, s, s], [0, s, s]],
        dtype=np.float64,
    )
    faces = np.array(
        [
            [0, 1, 2, 3],  # z = 0, normal +z
            [4, 7, 6, 5],  # z = s, normal -z
            [0, 4, 5, 1],  # y = 0, normal +y
            [3, 2, 6, 7],  # y = s, normal -y
            [0, 3, 7, 4],  # x = 0, normal +x
            [1, 5, 6, 2],  # x = s, normal -x
        ],
        dtype=np.int64,
    )
    return p, faces, ["z0", "z1", "y0", "y1", "x0", "x1"]


@pytest.fixture(scope="session")
def cornell() -> rs.Scene:
    return rs.load("cornell")
