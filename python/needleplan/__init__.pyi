# Type stubs of the needleplan package (see __init__.py for the docs).
import os
import pathlib
from typing import Any, Dict, Iterable, List, Mapping, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

from .errors import (
    Error as Error,
    FileError as FileError,
    GpuError as GpuError,
    InputError as InputError,
    InternalError as InternalError,
    NiftiError as NiftiError,
    NotFoundError as NotFoundError,
    ScenarioError as ScenarioError,
)

PathLike = Union[str, os.PathLike[str]]
Backend = str  # "auto" | "gpu" | "cpu"

class Scenario:
    @classmethod
    def load(cls, path: PathLike) -> Scenario: ...
    @classmethod
    def default(cls) -> Scenario: ...
    @classmethod
    def from_toml(cls, text: str, base_dir: PathLike = ...) -> Scenario: ...
    @classmethod
    def from_arrays(
        cls,
        labels: npt.ArrayLike,
        affine: npt.ArrayLike,
        *,
        obstacles: Optional[Mapping[str, Union[int, Sequence[int]]]] = ...,
        target: Optional[int] = ...,
        side: Optional[str] = ...,
        outside: Optional[Sequence[int]] = ...,
        no_entry: Optional[Sequence[int]] = ...,
        name: str = ...,
        **keys: Any,
    ) -> Scenario: ...
    def replace(self, mapping: Optional[Mapping[str, Any]] = ..., /, **keys: Any) -> Scenario: ...
    @property
    def name(self) -> str: ...
    def to_toml(self) -> str: ...
    def to_dict(self) -> Dict[str, Any]: ...
    def __getitem__(self, key: str) -> Any: ...

class Arc(NamedTuple):
    start: npt.NDArray[np.float64]
    heading: npt.NDArray[np.float64]
    curvature: float
    length: float

class Path(NamedTuple):
    method: str
    cost: float
    length_mm: float
    polyline: npt.NDArray[np.float64]
    arcs: List[Arc]

class Sweep:
    scenario: Scenario
    report: Dict[str, Any]
    table: Dict[str, npt.NDArray[Any]]
    paths: Dict[int, Path]
    summary: Dict[str, Any]
    manifest: Dict[str, Any]
    @property
    def folder(self) -> pathlib.Path: ...
    def __len__(self) -> int: ...
    def to_pandas(self) -> Any: ...
    def write(self, dir: PathLike, *, figures: bool = ...) -> List[pathlib.Path]: ...
    def markups(self, ids: Optional[Iterable[int]] = ...) -> Dict[str, Any]: ...
    def save_markups(self, path: PathLike, ids: Optional[Iterable[int]] = ...) -> pathlib.Path: ...

def sweep(
    scn: Scenario,
    *,
    backend: Backend = ...,
    threads: Optional[int] = ...,
    progress: bool = ...,
    out: Optional[PathLike] = ...,
    resume: bool = ...,
) -> Sweep: ...

class Plan(NamedTuple):
    entry: npt.NDArray[np.float64]
    heading: npt.NDArray[np.float64]
    goal_point: npt.NDArray[np.float64]
    best: Optional[str]
    paths: Dict[str, Optional[Path]]
    min_dist_mm: Dict[str, Optional[Dict[str, float]]]
    failure: Optional[Dict[str, Any]]
    document: Dict[str, Any]
    markups_document: Optional[Dict[str, Any]]
    @property
    def best_path(self) -> Optional[Path]: ...
    def save_markups(self, path: PathLike) -> pathlib.Path: ...

def plan(
    scn: Scenario,
    entry: Sequence[float],
    heading: Optional[Sequence[float]] = ...,
    *,
    sweep: Union[Sweep, PathLike, None] = ...,
) -> Plan: ...
def fields(
    scn: Scenario, *, backend: Backend = ..., closing_radius_mm: float = ...
) -> Dict[str, Tuple[npt.NDArray[np.float32], npt.NDArray[np.float64]]]: ...
def score(
    scn: Scenario, trajectories: Union[Mapping[str, npt.ArrayLike], Sequence[npt.ArrayLike]]
) -> Dict[str, Any]: ...

class Study(NamedTuple):
    table: Dict[str, npt.NDArray[Any]]
    folder: pathlib.Path
    report: Dict[str, Any]
    def to_pandas(self) -> Any: ...

def study(
    scn: Scenario,
    vary: Mapping[str, Union[str, Sequence[float]]],
    *,
    out: PathLike,
    backend: Backend = ...,
    threads: Optional[int] = ...,
    resume: bool = ...,
    progress: bool = ...,
) -> Study: ...
