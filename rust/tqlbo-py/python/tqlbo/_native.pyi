# SPDX-License-Identifier: GPL-3.0-or-later
# Type stubs of the compiled module tqlbo._native, which is the whole public API (the package
# re-exports it). The docstrings live in the Rust source (rust/tqlbo-py/src/*.rs). The native
# callables take their keyword options as **options (declared once, in Rust); this file spells
# them out. tests/test_api.py checks it against the module: mypy's stubtest (names, kinds,
# positional parameters) and _native._OPTIONS (every keyword and its default).

from collections.abc import Callable, Sequence
from typing import Any, Literal, final, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "Cancelled",
    "DeformBinding",
    "EnhanceBrush",
    "Error",
    "InternalError",
    "MeshError",
    "ParameterError",
    "Skeleton",
    "SkeletonContraction",
    "Smoother",
    "SolverError",
    "__version__",
    "laplacian",
    "skeleton",
    "skin_weights",
    "smooth",
]

__version__: str
_OPTIONS: dict[str, dict[str, Any]]

def _panic_for_test() -> None: ...

_Kind = Literal["tqlbo", "cotan", "uniform", "polygon"]
_Mass = Literal["ring", "barycentric", "voronoi"]
_Progress = Callable[[dict[str, Any]], object] | None
_Points = NDArray[np.float64]
_Indices = NDArray[np.int32]

# Exceptions (the hierarchy is documented in tqlbo.__doc__).
class Error(Exception): ...
class MeshError(Error, ValueError): ...
class ParameterError(Error, ValueError): ...
class SolverError(Error, RuntimeError): ...
class Cancelled(Error, RuntimeError): ...
class InternalError(Error, RuntimeError): ...

def laplacian(
    positions: ArrayLike,
    corner_verts: ArrayLike,
    face_offsets: ArrayLike,
    *,
    kind: _Kind = "tqlbo",
    normalized: bool = False,
    mass: _Mass = "ring",
) -> tuple[_Indices, _Indices, NDArray[np.float64], NDArray[np.float64]]: ...
@overload
def smooth(
    positions: ArrayLike,
    corner_verts: ArrayLike,
    face_offsets: ArrayLike,
    *,
    weights: ArrayLike | None = None,
    progress: _Progress = None,
    laplacian: _Kind = "tqlbo",
    lambda_factor: float = 0.01,
    lambda_border: float = 0.01,
    iterations: int = 1,
    use_volume_preserve: bool = True,
    use_normalized: bool = True,
    use_x: bool = True,
    use_y: bool = True,
    use_z: bool = True,
    invert_weights: bool = False,
    update_curvature: bool = True,
    solver: Literal["auto", "cholesky", "cg"] = "auto",
    mass: Literal["voronoi", "ring", "barycentric"] = "voronoi",
    volume_reference: tuple[tuple[float, float, float], float] | None = None,
    family: bool = False,
    krylov: bool = False,
    return_report: Literal[False] = False,
) -> _Points: ...
@overload
def smooth(
    positions: ArrayLike,
    corner_verts: ArrayLike,
    face_offsets: ArrayLike,
    *,
    weights: ArrayLike | None = None,
    progress: _Progress = None,
    laplacian: _Kind = "tqlbo",
    lambda_factor: float = 0.01,
    lambda_border: float = 0.01,
    iterations: int = 1,
    use_volume_preserve: bool = True,
    use_normalized: bool = True,
    use_x: bool = True,
    use_y: bool = True,
    use_z: bool = True,
    invert_weights: bool = False,
    update_curvature: bool = True,
    solver: Literal["auto", "cholesky", "cg"] = "auto",
    mass: Literal["voronoi", "ring", "barycentric"] = "voronoi",
    volume_reference: tuple[tuple[float, float, float], float] | None = None,
    family: bool = False,
    krylov: bool = False,
    return_report: Literal[True],
) -> tuple[_Points, dict[str, Any]]: ...
@final
class Smoother:
    def __new__(cls, positions: ArrayLike, corner_verts: ArrayLike, face_offsets: ArrayLike, *, laplacian: _Kind = "tqlbo") -> Smoother: ...
    @property
    def n_vertices(self) -> int: ...
    @property
    def laplacian(self) -> str: ...
    @property
    def family_snapshots(self) -> int: ...
    @property
    def krylov_steps(self) -> int: ...
    def clear_family(self) -> None: ...
    def prepare_family(
        self,
        positions: ArrayLike,
        lambdas: Sequence[float],
        *,
        weights: ArrayLike | None = None,
        progress: _Progress = None,
        lambda_factor: float = 0.01,
        lambda_border: float = 0.01,
        iterations: int = 1,
        use_volume_preserve: bool = True,
        use_normalized: bool = True,
        use_x: bool = True,
        use_y: bool = True,
        use_z: bool = True,
        invert_weights: bool = False,
        update_curvature: bool = True,
        solver: Literal["auto", "cholesky", "cg"] = "auto",
        mass: Literal["voronoi", "ring", "barycentric"] = "voronoi",
        volume_reference: tuple[tuple[float, float, float], float] | None = None,
        family: bool = False,
        krylov: bool = False,
        return_report: bool = False,
    ) -> int: ...
    @overload
    def smooth(
        self,
        positions: ArrayLike,
        *,
        weights: ArrayLike | None = None,
        progress: _Progress = None,
        lambda_factor: float = 0.01,
        lambda_border: float = 0.01,
        iterations: int = 1,
        use_volume_preserve: bool = True,
        use_normalized: bool = True,
        use_x: bool = True,
        use_y: bool = True,
        use_z: bool = True,
        invert_weights: bool = False,
        update_curvature: bool = True,
        solver: Literal["auto", "cholesky", "cg"] = "auto",
        mass: Literal["voronoi", "ring", "barycentric"] = "voronoi",
        volume_reference: tuple[tuple[float, float, float], float] | None = None,
        family: bool = False,
        krylov: bool = False,
        return_report: Literal[False] = False,
    ) -> _Points: ...
    @overload
    def smooth(
        self,
        positions: ArrayLike,
        *,
        weights: ArrayLike | None = None,
        progress: _Progress = None,
        lambda_factor: float = 0.01,
        lambda_border: float = 0.01,
        iterations: int = 1,
        use_volume_preserve: bool = True,
        use_normalized: bool = True,
        use_x: bool = True,
        use_y: bool = True,
        use_z: bool = True,
        invert_weights: bool = False,
        update_curvature: bool = True,
        solver: Literal["auto", "cholesky", "cg"] = "auto",
        mass: Literal["voronoi", "ring", "barycentric"] = "voronoi",
        volume_reference: tuple[tuple[float, float, float], float] | None = None,
        family: bool = False,
        krylov: bool = False,
        return_report: Literal[True],
    ) -> tuple[_Points, dict[str, Any]]: ...

@final
class Skeleton:
    @property
    def nodes(self) -> _Points: ...
    @property
    def edges(self) -> _Indices: ...
    @property
    def vertex_node(self) -> _Indices: ...
    @property
    def node_component(self) -> _Indices: ...
    @property
    def contracted(self) -> _Points: ...
    @property
    def components(self) -> list[dict[str, Any]]: ...
    @property
    def degrees(self) -> _Indices: ...
    @property
    def cycles(self) -> int: ...

def skeleton(
    positions: ArrayLike,
    corner_verts: ArrayLike,
    face_offsets: ArrayLike,
    *,
    progress: _Progress = None,
    laplacian: _Kind = "tqlbo",
    wl0: float | None = None,
    sl: float = 2.0,
    wh0: float = 1.0,
    wl_max: float = 2048.0,
    wh_max: float = 10000.0,
    wd: float = 0.0,
    volume_ratio: float = 1e-5,
    max_iterations: int = 30,
    row_cap: float = 1000.0,
    shape_weight: float = 0.1,
    sampling_weight: float = 1.0,
    refine: bool = True,
    prune: bool = True,
) -> Skeleton: ...
def skin_weights(
    positions: ArrayLike,
    corner_verts: ArrayLike,
    face_offsets: ArrayLike,
    bone_heads: ArrayLike,
    bone_tails: ArrayLike,
    *,
    progress: _Progress = None,
    max_influences: int = 4,
    laplacian: _Kind = "tqlbo",
    heat: float = 6.0,
    prune: float = 0.001,
    visibility: bool = True,
    segment_test: bool = False,
    smooth_cut: bool = True,
    near_cut: float = 0.1,
    smooth_passes: int = 1,
) -> NDArray[np.float32]: ...
@final
class SkeletonContraction:
    def __new__(
        cls,
        positions: ArrayLike,
        corner_verts: ArrayLike,
        face_offsets: ArrayLike,
        *,
        laplacian: _Kind = "tqlbo",
        wl0: float | None = None,
        sl: float = 2.0,
        wh0: float = 1.0,
        wl_max: float = 2048.0,
        wh_max: float = 10000.0,
        wd: float = 0.0,
        volume_ratio: float = 1e-5,
        max_iterations: int = 30,
        row_cap: float = 1000.0,
        shape_weight: float = 0.1,
        sampling_weight: float = 1.0,
        refine: bool = True,
        prune: bool = True,
    ) -> SkeletonContraction: ...
    @property
    def done(self) -> bool: ...
    @property
    def iteration(self) -> int: ...
    def step(self) -> bool: ...
    def progress(self) -> dict[str, Any]: ...
    def positions(self) -> _Points: ...
    def finish(self) -> Skeleton: ...

@final
class DeformBinding:
    def __new__(
        cls,
        positions: ArrayLike,
        corner_verts: ArrayLike,
        face_offsets: ArrayLike,
        anchor_weights: ArrayLike,
        *,
        laplacian: _Kind = "tqlbo",
        anchors: Literal["hard", "soft"] = "hard",
        strength: float = 1.0,
        laplacian_weight: float = 1.0,
        rotation: Literal["best_fit", "tangent_edge", "none"] = "best_fit",
        weighting: Literal["stiffness", "area"] = "stiffness",
        solver: Literal["auto", "cholesky", "qr"] = "auto",
        accelerate: bool = True,
        guidance: bool = True,
        energy: Literal["arap", "laplacian"] = "arap",
    ) -> DeformBinding: ...
    def solve(
        self,
        anchor_positions: ArrayLike,
        *,
        initial: ArrayLike | None = None,
        guess: ArrayLike | None = None,
        progress: _Progress = None,
        iterations: int = 2,
    ) -> _Points: ...
    def rotations(self, positions: ArrayLike) -> NDArray[np.float64]: ...
    def check_topology(self, n_vertices: int, corner_verts: ArrayLike, face_offsets: ArrayLike) -> None: ...
    @property
    def anchors(self) -> _Indices: ...
    @property
    def n_vertices(self) -> int: ...
    @property
    def n_faces(self) -> int: ...
    @property
    def n_corners(self) -> int: ...
    @property
    def connectivity_hash(self) -> int: ...
    @property
    def rest_positions(self) -> _Points: ...
    @property
    def differential_coordinates(self) -> _Points: ...
    @property
    def info(self) -> dict[str, Any]: ...

_Falloff = Literal["smooth", "sphere", "root", "sharp", "linear", "constant"]
_BrushSolver = Literal["auto", "cholesky", "pcg"]

@final
class EnhanceBrush:
    def __new__(
        cls,
        positions: ArrayLike,
        corner_verts: ArrayLike,
        face_offsets: ArrayLike,
        *,
        laplacian: Literal["tqlbo", "cotan", "uniform"] = "tqlbo",
    ) -> EnhanceBrush: ...
    @property
    def n_vertices(self) -> int: ...
    @property
    def connectivity_hash(self) -> int: ...
    @property
    def laplacian(self) -> str: ...
    @property
    def stats(self) -> dict[str, Any]: ...
    @property
    def in_stroke(self) -> bool: ...
    def dab(
        self,
        positions: ArrayLike,
        center: ArrayLike,
        radius: float,
        *,
        fixed: ArrayLike | None = None,
        strength: float = -10.0,
        falloff: _Falloff = "smooth",
        solver: _BrushSolver = "auto",
    ) -> tuple[_Indices, _Points]: ...
    def apply(
        self,
        positions: ArrayLike,
        center: ArrayLike,
        radius: float,
        *,
        fixed: ArrayLike | None = None,
        strength: float = -10.0,
        falloff: _Falloff = "smooth",
        solver: _BrushSolver = "auto",
    ) -> _Points: ...
    def begin_stroke(self, positions: ArrayLike) -> None: ...
    def stroke_dab(
        self,
        center: ArrayLike,
        radius: float,
        *,
        fixed: ArrayLike | None = None,
        strength: float = -10.0,
        falloff: _Falloff = "smooth",
        solver: _BrushSolver = "auto",
    ) -> tuple[_Indices, _Points]: ...
    def end_stroke(self) -> None: ...
