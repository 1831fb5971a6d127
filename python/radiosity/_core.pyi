"""Stubs of the extension module ``radiosity._core`` (crates/radiosity-py)."""

from os import PathLike
from typing import Any, Callable, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

__version__: str
SOLVERS: list[str]
FORM_FACTORS: list[str]
QUALITIES: list[str]
TONEMAPS: list[str]
SHADINGS: list[str]
HEMICUBE_RASTERS: list[str]
DIRECT_LIGHT: list[str]
SCENES: list[str]
IMAGE_EXTENSIONS: list[str]

_Progress = Callable[[str, int, int], Any]
_Path = Union[str, PathLike[str]]
_Vec3 = Union[Sequence[float], npt.ArrayLike]

class Camera:
    """A pinhole camera: eye ``origin``, a point ``target`` it looks at, ``up`` (default
    +y) and the horizontal field of view ``fov`` in degrees."""

    def __init__(
        self,
        origin: _Vec3,
        target: _Vec3,
        up: Optional[_Vec3] = None,
        fov: float = 40.0,
    ) -> None: ...
    @property
    def origin(self) -> tuple[float, float, float]: ...
    @property
    def target(self) -> tuple[float, float, float]: ...
    @property
    def up(self) -> tuple[float, float, float]: ...
    @property
    def fov(self) -> float: ...

class Scene:
    """Named objects of planar polygons with diffuse materials, and maybe a camera."""

    @staticmethod
    def load(name: str) -> Scene:
        """A built-in scene or a file; ``radiosity.load`` also issues the warnings."""
    @staticmethod
    def from_arrays(
        vertices: npt.ArrayLike,
        faces: npt.ArrayLike,
        rho: Optional[npt.ArrayLike] = None,
        emission: Optional[npt.ArrayLike] = None,
        objects: Optional[Union[Sequence[str], npt.ArrayLike]] = None,
        names: Optional[Sequence[str]] = None,
    ) -> Scene:
        """A scene from numpy arrays.

        ``vertices`` (v, 3); ``faces`` (m, k) vertex indices, counter-clockwise seen from
        the front, shorter polygons padded with -1 at the end of their row. ``rho`` diffuse
        reflectance (each channel in [0, 1); default 0.5) and ``emission`` emitted radiance
        L_e (default 0): a number, (3,) for every face, (m,) grey or (m, 3). ``objects``: a
        name per face, or an object index per face with ``names``; default one object.
        Raises ``InvalidArgumentError`` (a ``ValueError``) naming the array and the row.
        """
    @property
    def source(self) -> str: ...
    @property
    def objects(self) -> list[str]: ...
    @property
    def surfaces(self) -> int: ...
    @property
    def warnings(self) -> list[str]: ...
    @property
    def total_area(self) -> float: ...
    @property
    def camera(self) -> Optional[Camera]: ...
    @property
    def bounds(
        self,
    ) -> Optional[tuple[tuple[float, float, float], tuple[float, float, float]]]: ...
    def mesh(self, elements: Optional[int] = None, max_edge: Optional[float] = None) -> Mesh:
        """The element mesh: about ``elements`` elements, or every element edge at most
        ``max_edge``, or (neither) one element per surface."""
    def occluded(
        self,
        origins: npt.ArrayLike,
        directions: npt.ArrayLike,
        tmax: Union[float, npt.ArrayLike, None] = None,
    ) -> npt.NDArray[np.bool_]:
        """Whether each ray ``origins[k] + t * directions[k]``, ``0 < t < tmax[k]`` (default
        1: segments), hits a surface of the scene (both sides block). ``origins`` and
        ``directions`` (n, 3), ``tmax`` a number or (n,); float32 input is used as it is,
        other dtypes are converted once. Same BVH and answers as the solver's shadow rays."""

class Mesh:
    """The element mesh: the unknowns of the radiosity system (arrays are copies)."""

    def __len__(self) -> int: ...
    @property
    def centroids(self) -> npt.NDArray[np.float64]: ...
    @property
    def normals(self) -> npt.NDArray[np.float64]: ...
    @property
    def areas(self) -> npt.NDArray[np.float64]: ...
    @property
    def object_ids(self) -> npt.NDArray[np.int64]: ...
    @property
    def surface_ids(self) -> npt.NDArray[np.int64]: ...
    @property
    def object_names(self) -> list[str]: ...
    @property
    def vertices(self) -> npt.NDArray[np.float64]: ...
    @property
    def elements(self) -> npt.NDArray[np.int64]: ...
    @property
    def rho(self) -> npt.NDArray[np.float64]: ...
    @property
    def emitted_radiosity(self) -> npt.NDArray[np.float64]: ...

class Solution:
    """A solved scene: element radiosity, per-object means, statistics."""

    @property
    def b(self) -> npt.NDArray[np.float64]:
        """Element radiosity, (n, 3), W/m^2 per channel."""
    @property
    def objects(self) -> dict[str, npt.NDArray[np.float64]]:
        """Area-mean radiosity per object, (3,) each (as ``radiosity solve`` writes it)."""
    @property
    def object_areas(self) -> dict[str, float]: ...
    @property
    def exposed_areas(self) -> npt.NDArray[np.float64]: ...
    @property
    def history(self) -> list[float]: ...
    @property
    def converged(self) -> bool: ...
    @property
    def iterations(self) -> int: ...
    @property
    def residual(self) -> float: ...
    @property
    def solver(self) -> str: ...
    @property
    def mesh(self) -> Mesh: ...
    @property
    def stats(self) -> dict[str, Any]:
        """Phase timings and counts, with the keys of the CLI's ``--stats`` JSON."""
    def render(
        self,
        width: int = 512,
        height: int = 512,
        camera: Optional[Camera] = None,
        spp: Optional[int] = None,
        edge_spp: int = 64,
        shading: str = "smooth",
        direct: str = "pixel",
        light_samples: int = 4,
        seed: Optional[int] = None,
        progress: Optional[_Progress] = None,
    ) -> npt.NDArray[np.float32]:
        """(height, width, 3) float32 linear radiance, as ``radiosity render`` makes it:
        camera default the scene's (else an automatic view), ``spp`` default the quality's,
        ``direct="pixel"`` recomputes direct light per sample (``"mesh"``: the solution
        alone), ``seed`` default the solve's."""
    def export(
        self,
        path: _Path,
        ascii: bool = False,
        exposure: Optional[float] = None,
        tonemap: str = "aces",
    ) -> None:
        """Writes the lit element mesh, atomically: ``.ply`` or ``.glb`` (as ``radiosity
        export``: linear radiance in ``COLOR_0``, ``KHR_materials_unlit``)."""

def solve(
    target: Union[Scene, Mesh],
    solver: str = "auto",
    form_factors: Optional[str] = None,
    quality: str = "default",
    elements: Optional[int] = None,
    max_edge: Optional[float] = None,
    tolerance: Optional[float] = None,
    rays: Optional[int] = None,
    sampler: str = "sobol",
    max_iterations: int = 1000,
    overrelaxation: Optional[float] = None,
    visibility_rays: Optional[int] = None,
    hemicube_res: int = 128,
    hemicube_jitter: bool = False,
    hemicube_raster: str = "auto",
    seed: int = 0,
    indirect: bool = True,
    progress: Optional[_Progress] = None,
) -> Solution:
    """Solves the radiosity equation, as ``radiosity solve`` does with the same options: a
    Scene is meshed by the quality preset (or ``elements`` / ``max_edge``), a Mesh is solved
    as it is. ``solver="auto"`` picks exact form factors with Gauss-Seidel on small meshes and
    Monte Carlo gathering on large ones (``stats["solver"]`` says which); the Monte Carlo
    solvers (``mc-shooting``, ``mc-gathering``) take ``tolerance`` as the relative RMS error
    wanted, or a fixed ``rays`` total, and a ``sampler``; ``visibility_rays`` is the exact
    factors' samples per element side. ``indirect`` keeps the indirect irradiance for
    ``render(direct="pixel")``."""

def view_factors(
    target: Union[Scene, Mesh],
    method: str = "exact",
    group_by: Optional[str] = None,
    elements: Optional[int] = None,
    max_edge: Optional[float] = None,
    rays: int = 3,
    seed: int = 0,
    occlusion: bool = True,
    hemicube_res: int = 128,
    hemicube_jitter: bool = False,
    hemicube_raster: str = "auto",
    tolerance: float = 1e-3,
    max_elements: int = 20000,
    memory_limit_mib: int = 4096,
    sparse: bool = False,
    min_factor: float = 0.0,
    progress: Optional[_Progress] = None,
) -> Any: ...
def save_image(
    image: npt.ArrayLike,
    path: _Path,
    exposure: Optional[float] = None,
    tonemap: str = "aces",
) -> None:
    """Writes an (H, W, 3) linear radiance image: ``.png`` (tone mapped with ``exposure`` EV,
    default automatic, and ``tonemap``), ``.exr``, ``.hdr``, ``.pfm``; atomically."""

def read_image(path: _Path) -> npt.NDArray[np.float32]:
    """An image file as (H, W, 3) float32 linear radiance."""
