"""needleplan from Python: plan curved paths for steerable needles in deep brain
stimulation, sweep every cortical entry point, score trajectories planned elsewhere.

Coordinates are world millimetres, RAS+ (as nibabel's ``img.affine`` gives them);
affines are 4x4 arrays mapping voxel indices to mm; volumes are indexed ``[i, j, k]``
as nibabel's ``img.dataobj``.

>>> import needleplan as npl
>>> scn = npl.Scenario.default().replace(**{"needle.kappa_max": 0.03})
>>> sw = npl.sweep(scn)                       # doctest: +SKIP
>>> sw.to_pandas().nsmallest(10, "cost")      # doctest: +SKIP

The work runs in Rust with the GIL released; long calls show a progress bar (tqdm when
it is installed) and stop on Ctrl-C with :class:`KeyboardInterrupt`, leaving no
half-written file. Errors are :class:`needleplan.Error` subclasses that are also
``ValueError`` / ``FileNotFoundError`` / ``OSError`` / ``RuntimeError``
(:mod:`needleplan.errors`).
"""

from __future__ import annotations

import csv
import functools
import json
import os
import pathlib
import shutil
import sys
import tempfile
import time
import weakref
from typing import Any, Dict, Iterable, List, Mapping, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native
from .errors import (
    Error,
    FileError,
    GpuError,
    InputError,
    InternalError,
    NiftiError,
    NotFoundError,
    ScenarioError,
)

__all__ = [
    "Scenario",
    "Sweep",
    "Arc",
    "Path",
    "Plan",
    "Study",
    "sweep",
    "plan",
    "fields",
    "score",
    "study",
    "Error",
    "ScenarioError",
    "InputError",
    "NiftiError",
    "NotFoundError",
    "FileError",
    "GpuError",
    "InternalError",
]

PathLike = Union[str, "os.PathLike[str]"]

# How often a long call looks at Ctrl-C and the progress (s).
_POLL_S = 0.05

# Scenario keys whose value is a mask file: from_arrays writes an array given there.
_MASK_KEYS = ("target.mask", "entry.sulcus_mask", "entry.region_mask", "entry.no_entry_mask")


class Scenario:
    """A planning problem: the volume and label roles, the target, the entry region,
    the needle and the planner parameters. Immutable: :meth:`replace` returns a new one.

    Every key of ``needleplan scenario --print-default`` is a dotted name here
    (``"needle.kappa_max"``, ``"cost.r_c"``, ``"planner.method"``, ...).
    """

    __slots__ = ("_native", "_keep", "__weakref__")

    def __init__(self, native: Any, keep: Tuple[Any, ...] = ()):
        self._native = native
        # Temporary files a scenario made from arrays refers to, kept alive with it.
        self._keep = keep

    @classmethod
    def load(cls, path: PathLike) -> "Scenario":
        """Reads and validates a scenario TOML file (relative paths resolve from its folder)."""
        return cls(_native.NativeScenario.load(os.fspath(path)))

    @classmethod
    def default(cls) -> "Scenario":
        """The built-in default: the phantom brain, left STN, the paper's parameters."""
        return cls(_native.NativeScenario.default_scenario())

    @classmethod
    def from_toml(cls, text: str, base_dir: PathLike = ".") -> "Scenario":
        """Parses scenario TOML text; relative paths resolve from ``base_dir``."""
        return cls(_native.NativeScenario.from_toml(text, os.fspath(base_dir)))

    @classmethod
    def from_arrays(
        cls,
        labels: np.ndarray,
        affine: np.ndarray,
        *,
        obstacles: Optional[Mapping[str, Union[int, Sequence[int]]]] = None,
        target: Optional[int] = None,
        side: Optional[str] = None,
        outside: Optional[Sequence[int]] = None,
        no_entry: Optional[Sequence[int]] = None,
        name: str = "arrays",
        **keys: Any,
    ) -> "Scenario":
        """A scenario on a label volume held in memory (e.g. a nibabel image's
        ``np.asanyarray(img.dataobj)`` and ``img.affine``); no file is needed.

        ``labels``: a 3-D integer (or bool) array indexed ``[i, j, k]``; ``affine``: its
        4x4 voxel-to-RAS-mm matrix. ``obstacles`` maps each obstacle class name to its
        label(s), in order (default: the mni-dbs roles, vessels 3 and ventricles 2);
        ``target`` is the target label (default 4), ``side`` ``"left"``/``"right"``/
        ``"both"``; ``outside`` and ``no_entry`` list labels. Further keys are set as by
        :meth:`replace`; a mask key (``target.mask``, ``entry.sulcus_mask``,
        ``entry.region_mask``, ``entry.no_entry_mask``) may be an integer array on the
        same grid, or ``{"path": array, "labels": [...]}``.

        The arrays are written once to a private temporary NIfTI file that the
        scenario (and every scenario and sweep made from it) keeps alive; affines are
        stored as NIfTI's float32 sform, as nibabel's are.
        """
        vol = _label_array("labels", labels)
        aff = _affine_array(affine)
        tmp = tempfile.TemporaryDirectory(prefix="needleplan-arrays-")
        keep = (tmp,)
        path = os.path.join(tmp.name, "labels.nii")
        _write_volume(path, vol, aff)
        sets: Dict[str, Any] = {"name": name, "volume.path": path, "volume.t1": None}
        if obstacles is not None:
            sets["labels.obstacles"] = [
                {"name": str(k), "labels": _label_list(f"obstacles[{k!r}]", v)}
                for k, v in obstacles.items()
            ]
        if target is not None:
            sets["target.label"] = target
        if side is not None:
            sets["target.side"] = side
        if outside is not None:
            sets["labels.outside"] = _label_list("outside", outside)
        if no_entry is not None:
            sets["labels.no_entry"] = _label_list("no_entry", no_entry)
        for key, value in keys.items():
            if key in _MASK_KEYS:
                value = _mask_value(key, value, vol.shape, aff, tmp.name)
            sets[key] = value
        return cls.default()._replace(sets, keep)

    def replace(self, mapping: Optional[Mapping[str, Any]] = None, /, **keys: Any) -> "Scenario":
        """A new scenario with dotted keys set, validated as a scenario file would be
        (same messages); ``None`` resets a key to its default. Dotted names are not
        Python identifiers, so pass them as ``replace(**{"needle.kappa_max": 0.03})``
        or ``replace({"needle.kappa_max": 0.03})``. Raises :class:`ScenarioError`
        (a ``ValueError``) for an unknown key or a bad value (NaN, out of range)."""
        sets = dict(mapping or {})
        sets.update(keys)
        return self._replace(sets, self._keep)

    def _replace(self, sets: Mapping[str, Any], keep: Tuple[Any, ...]) -> "Scenario":
        native = self._native
        for key, value in sets.items():
            native = native.with_key(str(key), value)
        return Scenario(native, keep)

    @property
    def name(self) -> str:
        """The scenario's ``name`` (its default output folder, ``output/<name>/``)."""
        return self._native.name

    def to_toml(self) -> str:
        """The scenario as TOML with every default filled in (``scenario --check``)."""
        return self._native.to_toml()

    def to_dict(self) -> Dict[str, Any]:
        """The scenario as nested dicts, as :meth:`to_toml` lists it."""
        return json.loads(self._native.to_json())

    def __getitem__(self, key: str) -> Any:
        """The value of a dotted key (``scn["needle.kappa_max"]``)."""
        node: Any = self.to_dict()
        for part in key.split("."):
            if not isinstance(node, dict) or part not in node:
                raise KeyError(key)
            node = node[part]
        return node

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Scenario) and self._native == other._native

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"<needleplan.Scenario {self.name!r}>"


class Arc(NamedTuple):
    """One circular arc of a path (world mm): start point, unit start heading,
    curvature (1/mm, 0 for a straight piece) and arc length (mm)."""

    start: np.ndarray
    heading: np.ndarray
    curvature: float
    length: float


class Path(NamedTuple):
    """A planned path: its method (``line``, ``curve``, ``rrt``, ``map``), cost,
    length (mm), an ``(n, 3)`` polyline at most 1 mm apart (RAS mm) and its arcs."""

    method: str
    cost: float
    length_mm: float
    polyline: np.ndarray
    arcs: List[Arc]


def _path_of(rec: Mapping[str, Any], polyline_key: str = "polyline") -> Path:
    return Path(
        method=rec["method"],
        cost=float(rec["cost"]),
        length_mm=float(rec["length_mm"]),
        polyline=np.asarray(rec[polyline_key], dtype=np.float64).reshape(-1, 3),
        arcs=[
            Arc(
                np.asarray(a["start"], dtype=np.float64),
                np.asarray(a["heading"], dtype=np.float64),
                float(a["curvature"]),
                float(a["length"]),
            )
            for a in rec["arcs"]
        ],
    )


class Sweep:
    """The results of :func:`sweep`: one row per entry point and the best paths.

    - ``table``: dict of 1-D numpy columns, exactly the columns of ``results.csv``
      (``id`` as int64, flags as bool, other numbers as float64 with NaN where the
      CSV cell is empty, text as ``str`` arrays with "" where empty);
    - ``paths``: entry id -> :class:`Path` (the best path of each feasible entry);
    - ``summary``: ``summary.json``; ``manifest``: ``manifest.json`` (provenance);
    - ``report``: timings and counts of the run.
    """

    def __init__(self, scenario: Scenario, folder: str, report: Dict[str, Any], owned: bool):
        self.scenario = scenario
        self.report = report
        self._folder = folder
        self._cleanup = (
            weakref.finalize(self, shutil.rmtree, folder, ignore_errors=True) if owned else None
        )
        with open(os.path.join(folder, "summary.json"), encoding="utf-8") as f:
            self.summary: Dict[str, Any] = json.load(f)
        with open(os.path.join(folder, "manifest.json"), encoding="utf-8") as f:
            self.manifest: Dict[str, Any] = json.load(f)

    # The table and the paths are read from the sweep's files on first use, so that a
    # sweep that is only written (`sweep(scn).write(dir)`) costs what the CLI's does.
    @functools.cached_property
    def table(self) -> Dict[str, np.ndarray]:
        """The columns of ``results.csv`` (see the class docs)."""
        return _read_table(os.path.join(self._folder, "results.csv"))

    @functools.cached_property
    def paths(self) -> Dict[int, Path]:
        """Entry id -> its best :class:`Path` (``paths.json``)."""
        with open(os.path.join(self._folder, "paths.json"), encoding="utf-8") as f:
            return {int(p["id"]): _path_of(p["path"]) for p in json.load(f)}

    @property
    def folder(self) -> pathlib.Path:
        """Where the sweep's files are (a private temporary folder unless ``out`` was given)."""
        return pathlib.Path(self._folder)

    def __len__(self) -> int:
        return int(self.summary["entries"])

    def to_pandas(self):  # -> pandas.DataFrame
        """The table as a pandas DataFrame indexed by entry id (needs pandas)."""
        try:
            import pandas as pd
        except ImportError as e:  # pragma: no cover - depends on the environment
            raise ImportError("Sweep.to_pandas needs pandas: pip install pandas") from e
        return pd.DataFrame(self.table).set_index("id", drop=False)

    def write(self, dir: PathLike, *, figures: bool = True) -> List[pathlib.Path]:
        """Writes into ``dir`` what ``needleplan sweep --out DIR`` writes: the results,
        paths, summary, maps, manifest and journal of this sweep, then Fig. 7 and 8
        (unless ``figures=False``, as ``--no-figures``), the cortex map meshes,
        ``best_paths.mrk.json`` and ``report.html``. Every file goes through a
        temporary name and a rename. Returns the files written."""
        dest = os.path.abspath(os.fspath(dir))
        os.makedirs(dest, exist_ok=True)
        written: List[pathlib.Path] = []
        if os.path.realpath(dest) != os.path.realpath(self._folder):
            for name in sorted(os.listdir(self._folder)):
                src = os.path.join(self._folder, name)
                if name.startswith(".") or not os.path.isfile(src):
                    continue
                part = os.path.join(dest, f".{name}.partial-{os.getpid()}")
                try:
                    if self._cleanup is None:
                        raise OSError("not a private folder")
                    # A private sweep's files never change once written: share them.
                    os.link(src, part)
                except OSError:
                    shutil.copyfile(src, part)
                os.replace(part, os.path.join(dest, name))
                written.append(pathlib.Path(dest, name))
        files, skipped = _native.after_sweep(self.scenario._native, dest, figures)
        if skipped:
            print(f"warning: Fig. 7 and 8 skipped: {skipped}", file=sys.stderr)
        written.extend(pathlib.Path(f) for f in files)
        return written

    def markups(self, ids: Optional[Iterable[int]] = None) -> Dict[str, Any]:
        """The 3D Slicer markups document (one curve ``entry <id>`` per entry, RAS mm,
        cost and clearance in its description) of the best paths of ``ids`` (default:
        every feasible entry), as in ``best_paths.mrk.json``."""
        sel = None if ids is None else [int(i) for i in ids]
        return json.loads(_native.best_paths_markups(self._folder, sel))

    def save_markups(self, path: PathLike, ids: Optional[Iterable[int]] = None) -> pathlib.Path:
        """Writes :meth:`markups` of ``ids`` to ``path`` (a ``.mrk.json`` file to drag
        onto 3D Slicer)."""
        return _write_json(path, self.markups(ids))

    def __repr__(self) -> str:
        s = self.summary
        return (
            f"<needleplan.Sweep {self.scenario.name!r}: {s.get('entries')} entries, "
            f"{s.get('feasible_any')} feasible>"
        )


def sweep(
    scn: Scenario,
    *,
    backend: str = "auto",
    threads: Optional[int] = None,
    progress: bool = True,
    out: Optional[PathLike] = None,
    resume: bool = False,
) -> Sweep:
    """The exhaustive entry-point search of ``needleplan sweep``: every entry planned,
    the same results value for value.

    ``backend``: ``"auto"`` (GPU only when the adapter is a real GPU), ``"gpu"`` or
    ``"cpu"``; ``threads``: planning threads (default: all cores); ``progress``: a
    progress bar on stderr (tqdm when installed). ``out``: a folder to sweep into, as
    ``--out`` (with ``resume=True``, as ``--resume``); by default a private temporary
    folder, removed with the :class:`Sweep`. Ctrl-C stops the sweep within a moment
    and raises :class:`KeyboardInterrupt`; the entries finished so far stay journaled
    in ``out`` (so ``resume=True`` continues) and no file is left half written.
    """
    _check_scenario(scn)
    owned = out is None
    folder = tempfile.mkdtemp(prefix="needleplan-sweep-") if owned else os.path.abspath(os.fspath(out))
    command = [sys.executable, "-c", f"needleplan.sweep(Scenario {scn.name!r})"]
    try:
        job = _native.sweep_start(scn._native, folder, backend, threads, resume, command)
        _wait(job, progress, "planning")
        report = json.loads(job.result())
    except BaseException:
        if owned:
            shutil.rmtree(folder, ignore_errors=True)
        raise
    return Sweep(scn, folder, report, owned)


def _wait(job: Any, progress: bool, what: str) -> None:
    """Polls a native job until it ends, updating the progress bar; on Ctrl-C (or any
    exception) cancels it and waits until it has stopped before re-raising."""
    bar = _Progress(what) if progress else None
    try:
        while not job.wait(_POLL_S):
            if bar is not None:
                bar.update(*job.progress())
        if bar is not None:
            bar.update(*job.progress())
    except BaseException:
        job.cancel()
        while True:
            try:
                if job.wait(_POLL_S):
                    break
            except KeyboardInterrupt:
                continue
        raise
    finally:
        if bar is not None:
            bar.close()


class _Progress:
    """tqdm when installed, else one line on stderr rewritten in place."""

    def __init__(self, what: str):
        self.what = what
        self.tqdm = None
        self.last = (-1, -1)
        self.t0 = time.monotonic()
        try:
            from tqdm.auto import tqdm

            self.make = tqdm
        except ImportError:
            self.make = None

    def update(self, done: int, total: int) -> None:
        if (done, total) == self.last or total == 0:
            return
        self.last = (done, total)
        if self.make is not None:
            if self.tqdm is None:
                self.tqdm = self.make(total=total, initial=done, desc=self.what, unit="entries", leave=False)
            else:
                self.tqdm.update(done - self.tqdm.n)
        else:
            rate = done / max(time.monotonic() - self.t0, 1e-9)
            sys.stderr.write(f"\r{self.what} {done}/{total} entries, {rate:.0f}/s")
            sys.stderr.flush()

    def close(self) -> None:
        if self.tqdm is not None:
            self.tqdm.close()
        elif self.last != (-1, -1):
            sys.stderr.write("\n")
            sys.stderr.flush()


class Plan(NamedTuple):
    """The outcome of :func:`plan` from one entry: every method's path (or None),
    the chosen one (``best``, None when no path is feasible), and why not, when not.

    ``paths`` maps ``line``, ``curve``, ``rrt_star``, ``map`` to a :class:`Path` or
    None; ``min_dist_mm`` maps each of those to its minimum distance per obstacle
    class; ``failure`` holds the closest approach, tree extent and blocked flags of an
    entry without any path; ``document`` is ``path.json`` of ``needleplan plan``."""

    entry: np.ndarray
    heading: np.ndarray
    goal_point: np.ndarray
    best: Optional[str]
    paths: Dict[str, Optional[Path]]
    min_dist_mm: Dict[str, Optional[Dict[str, float]]]
    failure: Optional[Dict[str, Any]]
    document: Dict[str, Any]
    markups_document: Optional[Dict[str, Any]]

    @property
    def best_path(self) -> Optional[Path]:
        """The chosen path, or None."""
        key = {"rrt": "rrt_star"}.get(self.best or "", self.best)
        return None if key is None else self.paths[key]

    def save_markups(self, path: PathLike) -> pathlib.Path:
        """Writes the best path as a 3D Slicer curve (``path.mrk.json`` of ``plan``)."""
        if self.markups_document is None:
            raise InputError("no feasible path from this entry: nothing to save")
        return _write_json(path, self.markups_document)


def plan(
    scn: Scenario,
    entry: Sequence[float],
    heading: Optional[Sequence[float]] = None,
    *,
    sweep: Union["Sweep", PathLike, None] = None,
) -> Plan:
    """``needleplan plan``: line, arc and the map search (or RRT*, ``planner.method =
    "paper"``) from one entry point (RAS mm); ``heading`` defaults to the direction of
    the target. Raises :class:`InputError` for an entry outside the volume.

    ``sweep`` (a :class:`Sweep` or a sweep folder of the same scenario) is ``plan
    --from``: ``entry`` must be one of its entries; its heading and field are used, and
    its map path, evaluated again, stands for the map search when it is cheaper (the
    neighbour exchange can give an entry a path its own search does not find)."""
    _check_scenario(scn)
    e = _vec3("entry", entry)
    h = None if heading is None else _vec3("heading", heading)
    folder = None
    if sweep is not None:
        folder = str(sweep.folder if isinstance(sweep, Sweep) else os.fspath(sweep))
    doc = json.loads(_native.plan(scn._native, e, h, folder))
    out = doc["outcome"]
    paths = {
        k: (None if v is None else _path_of(v, "polyline_mm")) for k, v in out["paths"].items()
    }
    return Plan(
        entry=np.asarray(out["entry_mm"], dtype=np.float64),
        heading=np.asarray(out["heading"], dtype=np.float64),
        goal_point=np.asarray(doc["goal_point"], dtype=np.float64),
        best=out["best"],
        paths=paths,
        min_dist_mm={k: (None if v is None else v["min_dist_mm"]) for k, v in out["paths"].items()},
        failure=out["failure"],
        document=out,
        markups_document=doc["markups"],
    )


def fields(
    scn: Scenario, *, backend: str = "auto", closing_radius_mm: float = 10.0
) -> Dict[str, Tuple[np.ndarray, np.ndarray]]:
    """``needleplan fields``: name -> ``(array_mm, affine)`` for each obstacle class's
    exact distance map (mm to its nearest voxel centre, on the class's own grid) and
    ``"sulcal_depth"`` (mm below the brain's closed hull). Arrays are float32 indexed
    ``[i, j, k]``; affines are 4x4 voxel-to-RAS-mm."""
    _check_scenario(scn)
    out = {}
    for name, data, dims, affine in _native.fields(scn._native, backend, float(closing_radius_mm)):
        arr = np.asarray(data).reshape(tuple(dims), order="F")
        out[name] = (arr, np.asarray(affine, dtype=np.float64))
    return out


def score(
    scn: Scenario, trajectories: Union[Mapping[str, Any], Sequence[Any]]
) -> Dict[str, Any]:
    """``needleplan score``: scores trajectories planned elsewhere beside needleplan's
    best path from the same entry. ``trajectories`` maps a name to an ``(n, 3)``
    array of RAS mm points from entry to target (or is a list of such arrays).
    Returns ``scores.json`` as a dict (``trajectories``: per trajectory ``given`` and
    ``ours``) with ``markups``, the Slicer document of our paths."""
    _check_scenario(scn)
    items = trajectories.items() if isinstance(trajectories, Mapping) else (
        (f"trajectory {i + 1}", t) for i, t in enumerate(trajectories)
    )
    ts = []
    for name, pts in items:
        a = np.asarray(pts, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != 3:
            raise InputError(f"trajectory {name!r}: expected an (n, 3) array of points, got shape {a.shape}")
        ts.append((str(name), [tuple(map(float, p)) for p in a]))
    doc = json.loads(_native.score(scn._native, ts))
    out = doc["scores"]
    out["markups"] = doc["markups"]
    return out


class Study(NamedTuple):
    """The result of :func:`study`: ``table`` (``study.csv`` as numpy columns), the
    ``folder`` holding each point's sweep, ``study.csv`` and ``study.png``, and the
    ``report`` of the run."""

    table: Dict[str, np.ndarray]
    folder: pathlib.Path
    report: Dict[str, Any]

    def to_pandas(self):  # -> pandas.DataFrame
        """The table as a pandas DataFrame (needs pandas)."""
        import pandas as pd

        return pd.DataFrame(self.table)


def study(
    scn: Scenario,
    vary: Mapping[str, Any],
    *,
    out: PathLike,
    backend: str = "auto",
    threads: Optional[int] = None,
    resume: bool = False,
    progress: bool = True,
) -> Study:
    """``needleplan study``: one sweep per value of each key in ``vary`` (several keys:
    a grid, the first slowest), on fields computed once, into ``out``. A value is a
    list of numbers or a ``"START:STOP:COUNT"`` string, e.g.
    ``study(scn, vary={"needle.kappa_max": [0.02, 0.03]}, out="st")``. ``progress``
    shows the CLI's progress bars. It runs with the GIL released, but (unlike
    :func:`sweep`) Ctrl-C takes effect only when the study returns; ``resume=True``
    continues an interrupted one."""
    _check_scenario(scn)
    if not vary:
        raise InputError("study: vary needs at least one key")
    texts = []
    for key, values in vary.items():
        if isinstance(values, str):
            texts.append(f"{key}={values}")
        else:
            vals = np.atleast_1d(np.asarray(values, dtype=np.float64))
            texts.append(f"{key}=" + ",".join(repr(float(v)) for v in vals))
    folder = os.path.abspath(os.fspath(out))
    command = [sys.executable, "-c", "needleplan.study(...)"] + [f"--vary {t}" for t in texts]
    rep = json.loads(
        _native.study(scn._native, texts, folder, backend, threads, resume, progress, command)
    )
    csv_path = os.path.join(folder, "study.csv")
    table = _read_table(csv_path) if os.path.exists(csv_path) else {}
    return Study(table, pathlib.Path(folder), rep)


# ---- helpers ----------------------------------------------------------------


def _check_scenario(scn: Any) -> None:
    if not isinstance(scn, Scenario):
        raise TypeError(f"expected a needleplan.Scenario, got {type(scn).__name__}")


def _vec3(name: str, v: Sequence[float]) -> Tuple[float, float, float]:
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,):
        raise InputError(f"{name}: expected 3 coordinates (RAS mm), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: coordinates must be finite, got {a.tolist()}")
    return (float(a[0]), float(a[1]), float(a[2]))


def _label_array(what: str, a: Any) -> np.ndarray:
    arr = np.asanyarray(a)
    if arr.ndim != 3:
        raise InputError(f"{what}: expected a 3-D array indexed [i, j, k], got {arr.ndim}-D shape {arr.shape}")
    if arr.dtype == np.bool_:
        arr = arr.astype(np.uint8)
    if not np.issubdtype(arr.dtype, np.integer):
        raise InputError(
            f"{what}: expected an integer label array, got dtype {arr.dtype} "
            "(for nibabel use np.asanyarray(img.dataobj), not img.get_fdata())"
        )
    if arr.size and (int(arr.min()) < 0 or int(arr.max()) > 0xFFFFFFFF):
        raise InputError(f"{what}: labels must lie in [0, 4294967295], got [{arr.min()}, {arr.max()}]")
    if 0 in arr.shape:
        raise InputError(f"{what}: the volume is empty, shape {arr.shape}")
    return arr


def _affine_array(a: Any) -> np.ndarray:
    arr = np.asarray(a)
    if arr.shape != (4, 4):
        raise InputError(f"affine: expected a 4x4 array, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
        raise InputError(f"affine: expected real numbers, got dtype {arr.dtype}")
    return np.ascontiguousarray(arr, dtype=np.float64)


def _write_volume(path: str, vol: np.ndarray, affine: np.ndarray) -> None:
    flat = np.ravel(vol, order="F").astype(np.uint32, copy=False)
    _native.write_labels(path, np.ascontiguousarray(flat), list(vol.shape), affine)


def _label_list(what: str, v: Any) -> List[int]:
    vals = np.atleast_1d(np.asarray(v))
    if vals.ndim != 1 or not (np.issubdtype(vals.dtype, np.integer) or vals.size == 0):
        raise InputError(f"{what}: expected a label or a list of integer labels, got {v!r}")
    return [int(x) for x in vals]


def _mask_value(key: str, value: Any, shape: Tuple[int, ...], affine: np.ndarray, tmp: str) -> Any:
    spec = dict(value) if isinstance(value, Mapping) else {"path": value}
    arr = spec.get("path")
    if isinstance(arr, np.ndarray):
        mask = _label_array(key, arr)
        if mask.shape != shape:
            raise InputError(f"{key}: the mask's shape {mask.shape} is not the labels' {shape}")
        path = os.path.join(tmp, key.replace(".", "_") + ".nii")
        _write_volume(path, mask, affine)
        spec["path"] = path
    return spec


def _write_json(path: PathLike, doc: Any) -> pathlib.Path:
    p = pathlib.Path(path)
    part = p.with_name(f".{p.name}.partial-{os.getpid()}")
    part.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    os.replace(part, p)
    return p


def _column(name: str, values: List[str]) -> np.ndarray:
    """A CSV column as numpy: int64 for ``id``, bool for true/false, float64 (NaN for
    empty cells) for numbers, else str (empty cells as "")."""
    if name == "id":
        return np.array([int(v) for v in values], dtype=np.int64)
    present = [v for v in values if v != ""]
    if present and all(v in ("true", "false") for v in present) and len(present) == len(values):
        return np.array([v == "true" for v in values], dtype=bool)
    try:
        return np.array([float(v) if v != "" else np.nan for v in values], dtype=np.float64)
    except ValueError:
        return np.array(values, dtype=str)


def _read_table(path: str) -> Dict[str, np.ndarray]:
    """A CSV file written by needleplan as a dict of 1-D numpy columns, in file order."""
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    cols = list(zip(*body)) if body else [()] * len(header)
    return {name: _column(name, list(col)) for name, col in zip(header, cols)}
