"""radiosity: global illumination of diffuse scenes by the radiosity method, from Python.

The five steps of the core library, with numpy in and out::

    import radiosity as rs
    scene = rs.load("cornell")                 # or rs.Scene.from_arrays(vertices, faces, ...)
    mesh = scene.mesh(elements=4000)           # numpy: centroids, normals, areas, object_ids
    F = rs.view_factors(mesh)                  # (n, n) float64, F[i, j]: i's energy reaching j
    sol = rs.solve(scene, quality="preview")   # sol.b (n, 3), sol.objects {name: (3,)}
    img = sol.render(width=256, height=256)    # (H, W, 3) float32 linear radiance
    rs.save_image(img, "cornell.png")

Names, defaults and error messages are the CLI's (``radiosity --help``); the valid names are
``SOLVERS``, ``FORM_FACTORS``, ``QUALITIES``, ``TONEMAPS``, ``SHADINGS``, ``HEMICUBE_RASTERS``,
``DIRECT_LIGHT``, ``SCENES``. Long calls release the GIL, stop on Ctrl-C with
``KeyboardInterrupt`` and take an optional ``progress(phase, done, total)`` callback.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Literal, Optional, Union, overload

import numpy as np
import numpy.typing as npt

from . import _core
from ._core import (
    DIRECT_LIGHT,
    FORM_FACTORS,
    HEMICUBE_RASTERS,
    IMAGE_EXTENSIONS,
    QUALITIES,
    SCENES,
    SHADINGS,
    SOLVERS,
    TONEMAPS,
    Camera,
    Mesh,
    Scene,
    Solution,
    __version__,
    read_image,
    save_image,
    solve,
)
from .errors import (
    Error,
    InvalidArgumentError,
    OutputError,
    SceneError,
    SceneFileError,
    TooLargeError,
    UnknownNameError,
    UnknownSceneError,
)

if TYPE_CHECKING:
    from os import PathLike

__all__ = [
    "DIRECT_LIGHT",
    "FORM_FACTORS",
    "HEMICUBE_RASTERS",
    "IMAGE_EXTENSIONS",
    "QUALITIES",
    "SCENES",
    "SHADINGS",
    "SOLVERS",
    "TONEMAPS",
    "Camera",
    "Error",
    "InvalidArgumentError",
    "Mesh",
    "ObjectFactors",
    "OutputError",
    "RadiosityWarning",
    "Scene",
    "SceneError",
    "SceneFileError",
    "Solution",
    "TooLargeError",
    "UnknownNameError",
    "UnknownSceneError",
    "__version__",
    "load",
    "read_image",
    "save_image",
    "solve",
    "view_factors",
]

Progress = Callable[[str, int, int], Any]
"""``progress(phase, done, total)``: called on the calling thread about 20 times a second
while a long call runs, and once at its end."""


class RadiosityWarning(UserWarning):
    """Something found while loading a scene (a missing material, a dropped face)."""


def load(name: Union[str, PathLike[str]]) -> Scene:
    """A built-in scene (``SCENES``: ``"cornell"``) or a file: Wavefront ``.obj`` (+ MTL),
    NIST View3D ``.vs3``, legacy VTK ``.vtk``. Warnings found while reading are issued as
    :class:`RadiosityWarning` (and kept in ``scene.warnings``).

    Raises :class:`SceneError` (with ``file`` and ``line``) for a malformed file,
    :class:`UnknownSceneError` for a name that is neither a file nor a built-in scene.
    """
    scene = Scene.load(os.fspath(name))
    for w in scene.warnings:
        warnings.warn(w, RadiosityWarning, stacklevel=2)
    return scene


@dataclass(frozen=True)
class ObjectFactors:
    """Object-to-object view factors, as ``radiosity view-factors`` writes them to JSON.

    ``matrix[a, b]`` is the area-weighted fraction of the energy leaving object ``a`` that
    reaches object ``b``; ``areas[a] * matrix[a, b] == areas[b] * matrix[b, a]``.
    """

    names: list[str]
    areas: npt.NDArray[np.float64]
    matrix: npt.NDArray[np.float64]
    elements: int
    """Elements of the mesh the factors come from (the finest level when refined)."""
    converged: Optional[bool] = None
    """Refined factors: whether the last refinement changed no factor by more than the
    tolerance (None when a mesh was given)."""
    change: Optional[float] = None
    """Refined factors: the largest change of a factor at the last refinement."""


@overload
def view_factors(
    target: Union[Scene, Mesh],
    method: str = ...,
    *,
    group_by: Literal["object"],
    sparse: Literal[False] = ...,
    elements: Optional[int] = ...,
    max_edge: Optional[float] = ...,
    rays: int = ...,
    seed: int = ...,
    occlusion: bool = ...,
    hemicube_res: int = ...,
    hemicube_jitter: bool = ...,
    hemicube_raster: str = ...,
    tolerance: float = ...,
    max_elements: int = ...,
    memory_limit_mib: int = ...,
    min_factor: float = ...,
    progress: Optional[Progress] = ...,
) -> ObjectFactors: ...
@overload
def view_factors(
    target: Scene,
    method: str = ...,
    *,
    group_by: None = ...,
    sparse: Literal[False] = ...,
    elements: Optional[int] = ...,
    max_edge: Optional[float] = ...,
    rays: int = ...,
    seed: int = ...,
    occlusion: bool = ...,
    hemicube_res: int = ...,
    hemicube_jitter: bool = ...,
    hemicube_raster: str = ...,
    tolerance: float = ...,
    max_elements: int = ...,
    memory_limit_mib: int = ...,
    min_factor: float = ...,
    progress: Optional[Progress] = ...,
) -> ObjectFactors: ...
@overload
def view_factors(
    target: Union[Scene, Mesh],
    method: str = ...,
    *,
    group_by: Optional[Literal["element"]] = ...,
    sparse: Literal[True],
    elements: Optional[int] = ...,
    max_edge: Optional[float] = ...,
    rays: int = ...,
    seed: int = ...,
    occlusion: bool = ...,
    hemicube_res: int = ...,
    hemicube_jitter: bool = ...,
    hemicube_raster: str = ...,
    tolerance: float = ...,
    max_elements: int = ...,
    memory_limit_mib: int = ...,
    min_factor: float = ...,
    progress: Optional[Progress] = ...,
) -> Any: ...
@overload
def view_factors(
    target: Mesh,
    method: str = ...,
    *,
    group_by: Optional[Literal["element"]] = ...,
    sparse: Literal[False] = ...,
    elements: None = ...,
    max_edge: None = ...,
    rays: int = ...,
    seed: int = ...,
    occlusion: bool = ...,
    hemicube_res: int = ...,
    hemicube_jitter: bool = ...,
    hemicube_raster: str = ...,
    tolerance: float = ...,
    max_elements: int = ...,
    memory_limit_mib: int = ...,
    min_factor: float = ...,
    progress: Optional[Progress] = ...,
) -> npt.NDArray[np.float64]: ...
@overload
def view_factors(
    target: Scene,
    method: str = ...,
    *,
    group_by: Literal["element"],
    sparse: Literal[False] = ...,
    elements: Optional[int] = ...,
    max_edge: Optional[float] = ...,
    rays: int = ...,
    seed: int = ...,
    occlusion: bool = ...,
    hemicube_res: int = ...,
    hemicube_jitter: bool = ...,
    hemicube_raster: str = ...,
    tolerance: float = ...,
    max_elements: int = ...,
    memory_limit_mib: int = ...,
    min_factor: float = ...,
    progress: Optional[Progress] = ...,
) -> npt.NDArray[np.float64]: ...
def view_factors(
    target: Union[Scene, Mesh],
    method: str = "exact",
    *,
    group_by: Optional[Literal["object", "element"]] = None,
    sparse: bool = False,
    elements: Optional[int] = None,
    max_edge: Optional[float] = None,
    rays: int = 3,
    seed: int = 0,
    occlusion: bool = True,
    hemicube_res: int = 128,
    hemicube_jitter: bool = False,
    hemicube_raster: str = "auto",
    tolerance: float = 1e-3,
    max_elements: int = 20_000,
    memory_limit_mib: int = 4096,
    min_factor: float = 0.0,
    progress: Optional[Progress] = None,
) -> Union[ObjectFactors, npt.NDArray[np.float64], Any]:
    """View (form) factors, as ``radiosity view-factors`` computes them.

    ``F[i, j]`` is the fraction of the energy leaving element ``i`` that arrives at element
    ``j``; ``A_i F_ij = A_j F_ji``; in a closed scene every row sums to 1.

    - A :class:`Mesh`: the ``(n, n)`` float64 element matrix (``group_by="element"``, the
      default), or object factors (``group_by="object"``).
    - A :class:`Scene`: object factors refined until no factor changes by more than
      ``tolerance`` (at most ``max_elements``), or on the mesh ``elements=`` / ``max_edge=``
      makes; ``group_by="element"`` meshes it (one element per surface unless told).
    - ``sparse=True``: a ``scipy.sparse.csr_array`` of the factors above ``min_factor``,
      computed row by row without the dense matrix (needs scipy).

    ``method`` is one of ``FORM_FACTORS`` (``exact``, ``adaptive``, ``hemicube``); ``rays``
    stratified visibility samples per element side (``exact``), ``seed`` their seed,
    ``occlusion=False`` the unoccluded factors, ``hemicube_*`` the hemicube's settings;
    ``memory_limit_mib`` bounds the dense matrix (:class:`TooLargeError` above it).
    """
    out = _core.view_factors(
        target,
        method,
        group_by=group_by,
        elements=elements,
        max_edge=max_edge,
        rays=rays,
        seed=seed,
        occlusion=occlusion,
        hemicube_res=hemicube_res,
        hemicube_jitter=hemicube_jitter,
        hemicube_raster=hemicube_raster,
        tolerance=tolerance,
        max_elements=max_elements,
        memory_limit_mib=memory_limit_mib,
        sparse=sparse,
        min_factor=min_factor,
        progress=progress,
    )
    if isinstance(out, np.ndarray):
        return out
    if sparse:
        from scipy.sparse import csr_array

        n = int(out["n"])
        return csr_array((out["data"], out["indices"], out["indptr"]), shape=(n, n))
    return ObjectFactors(
        names=list(out["names"]),
        areas=out["areas"],
        matrix=out["matrix"],
        elements=int(out["elements"]),
        converged=out.get("converged"),
        change=out.get("change"),
    )
