//! `needleplan._native`: the Rust side of the Python package. It exposes the library's
//! scenario, sweep, plan, fields, score and study as a few plain functions; the
//! Python package (`python/needleplan/`) builds the user-facing API on them (tables,
//! progress bars, Ctrl-C, exception classes).
//!
//! Rules kept here: every long call runs with the GIL released; every library error
//! becomes the Python exception class that `needleplan/errors.py` names for its kind,
//! with the library's one-line message; a panic never crosses into Python (it becomes
//! `needleplan.InternalError`). Results travel as the JSON documents the CLI writes,
//! or as numpy arrays.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::sync::mpsc;
use std::sync::Mutex;
use std::time::Duration;

use glam::DVec3;
use numpy::{PyArray1, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

use needleplan::gpu::Backend;
use needleplan::sweep::{Control, SweepOptions};
use needleplan::{Error, Grid, LabelVolume, Scenario};

/// A library error as the Python exception of its kind (classes in `needleplan.errors`).
fn to_py(py: Python<'_>, e: Error) -> PyErr {
    let class = match &e {
        Error::Cancelled => return PyKeyboardInterrupt::new_err("sweep cancelled"),
        Error::Io { cause, .. } if cause.kind() == std::io::ErrorKind::NotFound => "NotFoundError",
        Error::Io { .. } => "FileError",
        Error::Nifti { .. } => "NiftiError",
        Error::Scenario(_) | Error::Param { .. } => "ScenarioError",
        Error::Gpu(_) => "GpuError",
        Error::Input(_) => "InputError",
    };
    error_of(py, class, e.to_string())
}

/// An instance of `needleplan.errors.<class>` with `msg`.
fn error_of(py: Python<'_>, class: &str, msg: String) -> PyErr {
    let made = py
        .import("needleplan.errors")
        .and_then(|m| m.getattr(class))
        .and_then(|c| c.call1((msg.clone(),)));
    match made {
        Ok(obj) => PyErr::from_value(obj),
        Err(e) => e,
    }
}

/// Runs `f`, turning a panic into an `Err` with its message (never unwinding into Python).
fn guarded<T>(f: impl FnOnce() -> needleplan::Result<T>) -> Result<needleplan::Result<T>, String> {
    catch_unwind(AssertUnwindSafe(f)).map_err(|p| panic_message(&p))
}

fn panic_message(p: &Box<dyn std::any::Any + Send>) -> String {
    let what = p
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into());
    format!("internal error (a bug in needleplan): {what}")
}

/// Runs `f` without the GIL and converts its outcome to a Python result.
fn run_detached<T: Send>(
    py: Python<'_>,
    f: impl FnOnce() -> needleplan::Result<T> + Send,
) -> PyResult<T> {
    match py.detach(|| guarded(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_py(py, e)),
        Err(msg) => Err(error_of(py, "InternalError", msg)),
    }
}

fn json_text<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string(v).expect("documents serialise")
}

/// A scenario (immutable; every change makes a new one).
#[pyclass(name = "NativeScenario", module = "needleplan._native", frozen)]
#[derive(Clone)]
struct PyScenario {
    inner: Scenario,
}

#[pymethods]
impl PyScenario {
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let inner = run_detached(py, || Scenario::load(&path))?;
        Ok(PyScenario { inner })
    }

    #[staticmethod]
    fn default_scenario() -> Self {
        PyScenario {
            inner: Scenario::default(),
        }
    }

    #[staticmethod]
    fn from_toml(py: Python<'_>, text: &str, base_dir: PathBuf) -> PyResult<Self> {
        let inner = Scenario::from_toml(text, &base_dir).map_err(|e| to_py(py, e))?;
        Ok(PyScenario { inner })
    }

    /// The scenario with `key` set to `value` (None: back to its default), validated.
    fn with_key(&self, py: Python<'_>, key: &str, value: &Bound<'_, PyAny>) -> PyResult<Self> {
        let v = if value.is_none() {
            None
        } else {
            Some(to_toml(key, value)?)
        };
        let inner = self.inner.with_key(key, v).map_err(|e| to_py(py, e))?;
        Ok(PyScenario { inner })
    }

    fn to_toml(&self) -> String {
        self.inner.to_toml()
    }

    /// Every key and value as JSON (the TOML table of `to_toml`).
    fn to_json(&self) -> String {
        json_text(&needleplan::scenario::keys::as_table(&self.inner))
    }

    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }

    #[getter]
    fn base_dir(&self) -> PathBuf {
        self.inner.base_dir.clone()
    }

    #[getter]
    fn has_targets(&self) -> bool {
        !self.inner.targets.is_empty()
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        match other.cast::<PyScenario>() {
            Ok(o) => o.get().inner == self.inner,
            Err(_) => false,
        }
    }
}

/// A Python value as a TOML value for scenario key `key` (bool, int, float, str, and
/// lists and dicts of them; numpy scalars through `__index__` / `__float__`).
fn to_toml(key: &str, v: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    let type_err = || {
        let t = v
            .get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_else(|_| "?".into());
        pyo3::exceptions::PyTypeError::new_err(format!(
            "scenario: {key}: a value of type {t} cannot be a scenario value (use bool, int, float, str, list or dict)"
        ))
    };
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(toml::Value::Integer(v.extract()?));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, x) in d.iter() {
            let k: String = k.extract().map_err(|_| type_err())?;
            if !x.is_none() {
                t.insert(k.clone(), to_toml(&format!("{key}.{k}"), &x)?);
            }
        }
        return Ok(toml::Value::Table(t));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let mut a = Vec::new();
        for x in v.try_iter()? {
            a.push(to_toml(key, &x?)?);
        }
        return Ok(toml::Value::Array(a));
    }
    // numpy scalars and other number-likes.
    if v.hasattr("__index__")? {
        let i: i64 = v.call_method0("__index__")?.extract()?;
        return Ok(toml::Value::Integer(i));
    }
    if v.hasattr("dtype")? && v.hasattr("__float__")? {
        let f: f64 = v.call_method0("__float__")?.extract()?;
        return Ok(toml::Value::Float(f));
    }
    if v.hasattr("tolist")? {
        return to_toml(key, &v.call_method0("tolist")?);
    }
    Err(type_err())
}

fn parse_backend(s: &str) -> PyResult<Backend> {
    match s {
        "auto" => Ok(Backend::Auto),
        "gpu" => Ok(Backend::Gpu),
        "cpu" => Ok(Backend::Cpu),
        _ => Err(pyo3::exceptions::PyValueError::new_err(format!(
            "backend: {s:?} is not one of \"auto\", \"gpu\", \"cpu\""
        ))),
    }
}

/// Runs `f` on a pool of `threads` threads (the global pool when None).
fn on_threads<T: Send>(
    threads: Option<usize>,
    f: impl FnOnce() -> needleplan::Result<T> + Send,
) -> needleplan::Result<T> {
    match threads {
        None => f(),
        Some(n) => {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| Error::Input(format!("threads: {e}")))?;
            pool.install(f)
        }
    }
}

fn check_threads(threads: Option<usize>) -> PyResult<()> {
    if threads == Some(0) {
        return Err(pyo3::exceptions::PyValueError::new_err(
            "threads must be at least 1",
        ));
    }
    Ok(())
}

type JobResult = Result<needleplan::Result<String>, String>;

/// A sweep running on its own thread: Python polls it (`wait` releases the GIL), reads
/// its progress, cancels it on Ctrl-C and collects its report.
#[pyclass(module = "needleplan._native", frozen)]
struct SweepJob {
    control: Control,
    rx: Mutex<Option<mpsc::Receiver<JobResult>>>,
    done: Mutex<Option<JobResult>>,
    thread: Mutex<Option<std::thread::JoinHandle<()>>>,
}

#[pymethods]
impl SweepJob {
    /// `(entries finished, entries of the run)`.
    fn progress(&self) -> (usize, usize) {
        self.control.progress()
    }

    /// Asks the sweep to stop at its next check (within one lockstep group).
    fn cancel(&self) {
        self.control.cancel();
    }

    /// Waits up to `timeout_s` seconds without the GIL; True when the sweep has ended.
    fn wait(&self, py: Python<'_>, timeout_s: f64) -> bool {
        if self.done.lock().expect("job lock").is_some() {
            return true;
        }
        let got = py.detach(|| {
            let rx = self.rx.lock().expect("job lock");
            match rx.as_ref() {
                Some(rx) => match rx.recv_timeout(Duration::from_secs_f64(timeout_s.max(0.0))) {
                    Ok(r) => Some(r),
                    Err(mpsc::RecvTimeoutError::Timeout) => None,
                    Err(mpsc::RecvTimeoutError::Disconnected) => Some(Err(
                        "internal error: the sweep thread ended without a result".into(),
                    )),
                },
                None => None,
            }
        });
        match got {
            Some(r) => {
                *self.done.lock().expect("job lock") = Some(r);
                *self.rx.lock().expect("job lock") = None;
                if let Some(t) = self.thread.lock().expect("job lock").take() {
                    let _ = py.detach(|| t.join());
                }
                true
            }
            None => false,
        }
    }

    /// The report (JSON text) of a finished sweep, or its error raised.
    fn result(&self, py: Python<'_>) -> PyResult<String> {
        match self.done.lock().expect("job lock").as_ref() {
            None => Err(error_of(
                py,
                "InternalError",
                "the sweep has not ended".into(),
            )),
            Some(Ok(Ok(s))) => Ok(s.clone()),
            Some(Ok(Err(e))) => Err(to_py(py, clone_error(e))),
            Some(Err(msg)) => Err(error_of(py, "InternalError", msg.clone())),
        }
    }
}

/// A copy of an error for raising it again (the library's errors are not `Clone`).
fn clone_error(e: &Error) -> Error {
    match e {
        Error::Io { path, cause } => Error::Io {
            path: path.clone(),
            cause: std::io::Error::new(cause.kind(), cause.to_string()),
        },
        Error::Nifti { path, msg } => Error::Nifti {
            path: path.clone(),
            msg: msg.clone(),
        },
        Error::Scenario(m) => Error::Scenario(m.clone()),
        Error::Param { name, msg } => Error::Param {
            name,
            msg: msg.clone(),
        },
        Error::Gpu(m) => Error::Gpu(m.clone()),
        Error::Input(m) => Error::Input(m.clone()),
        Error::Cancelled => Error::Cancelled,
    }
}

/// Starts `needleplan sweep` of `scn` into `out` (what `sweep::run_sweep` writes:
/// results, paths, summary, maps, manifest, journal) on a thread of its own.
#[pyfunction]
#[pyo3(signature = (scn, out, backend, threads, resume, command_line))]
fn sweep_start(
    scn: &PyScenario,
    out: PathBuf,
    backend: &str,
    threads: Option<usize>,
    resume: bool,
    command_line: Vec<String>,
) -> PyResult<SweepJob> {
    let backend = parse_backend(backend)?;
    check_threads(threads)?;
    let control = Control::default();
    let opts = SweepOptions {
        out,
        resume,
        backend,
        progress: false,
        command_line,
        control: control.clone(),
        ..Default::default()
    };
    let scn = scn.inner.clone();
    let (tx, rx) = mpsc::channel();
    let thread = std::thread::Builder::new()
        .name("needleplan-sweep".into())
        .spawn(move || {
            let r = guarded(|| {
                if !scn.targets.is_empty() {
                    return Err(Error::Input(format!(
                        "scenario {:?} has [[targets]]; sweep one target at a time (Scenario.targets())",
                        scn.name
                    )));
                }
                on_threads(threads, || {
                    let rep = needleplan::sweep::run_sweep(&scn, &opts)?;
                    Ok(json_text(&serde_json::json!({
                        "finished": rep.summary.is_some(),
                        "planned_now": rep.planned_now,
                        "resumed": rep.resumed,
                        "entries_in_run": rep.entries_in_run,
                        "wall_seconds": rep.wall_seconds,
                        "planning_seconds": rep.planning_seconds,
                        "fields_seconds": rep.fields_seconds,
                        "edges_evaluated": rep.edges_evaluated,
                        "compute_device": rep.compute_device,
                        "filters": rep.filters.to_string(),
                    })))
                })
            });
            let _ = tx.send(r);
        })
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(format!("cannot start the sweep thread: {e}")))?;
    Ok(SweepJob {
        control,
        rx: Mutex::new(Some(rx)),
        done: Mutex::new(None),
        thread: Mutex::new(Some(thread)),
    })
}

/// What `needleplan sweep` writes after the sweep itself: Fig. 7 and 8 (with `figures`),
/// the cortex map meshes, `best_paths.mrk.json` and `report.html`. Returns the files
/// written and, when the figures were skipped, why.
#[pyfunction]
fn after_sweep(
    py: Python<'_>,
    scn: &PyScenario,
    dir: PathBuf,
    figures: bool,
) -> PyResult<(Vec<PathBuf>, Option<String>)> {
    let scn = scn.inner.clone();
    let done = run_detached(py, || needleplan::report::after_sweep(&scn, &dir, figures))?;
    let mut files: Vec<PathBuf> = done.figures.iter().map(|w| w.path.clone()).collect();
    files.extend(done.files);
    Ok((files, done.figures_skipped))
}

/// `needleplan plan` without its files: the outcome document of `path.json` and the
/// Slicer markups of the best path (JSON text). With `sweep_dir` (`plan --from`): an
/// entry of that sweep of the same scenario, with its heading, its field, and its map
/// path when cheaper.
#[pyfunction]
#[pyo3(signature = (scn, entry, heading=None, sweep_dir=None))]
fn plan(
    py: Python<'_>,
    scn: &PyScenario,
    entry: [f64; 3],
    heading: Option<[f64; 3]>,
    sweep_dir: Option<PathBuf>,
) -> PyResult<String> {
    use needleplan::planner::export;
    use needleplan::sweep::single::{plan_entry, EntryRequest};
    let given = scn.inner.clone();
    run_detached(py, move || {
        let req = EntryRequest {
            entry,
            heading,
            sweep: sweep_dir,
            cost_to_go: None,
            cli: false,
        };
        let p = plan_entry(&given, &req)?;
        let (e, h, out, world) = (p.entry, p.heading, &p.outcome, &p.world);
        let doc = export::outcome_json(e, h, out, &world.fields);
        let markups = out
            .best_path()
            .map(|b| export::slicer_markups(b, b.method.name()));
        Ok(json_text(&serde_json::json!({
            "outcome": doc,
            "markups": markups,
            "goal_point": world.goal_point.to_array(),
            "obstacle_classes": world.fields.names,
        })))
    })
}

/// A volume's data as a 1-D float32 array in voxel order (x fastest) with its 4×4
/// `world_from_voxel` (row-major) and dims.
type NativeVolume<'py> = (String, Bound<'py, PyArray1<f32>>, [usize; 3], [[f64; 4]; 4]);

fn affine_rows(g: &Grid) -> [[f64; 4]; 4] {
    let m = g.world_from_voxel.transpose().to_cols_array_2d();
    // transpose's columns are the original's rows
    [m[0], m[1], m[2], m[3]]
}

/// `needleplan fields` without its files: one distance map (mm) per obstacle class on
/// its grid, and the sulcal depth.
#[pyfunction]
#[pyo3(signature = (scn, backend, closing_radius_mm))]
fn fields<'py>(
    py: Python<'py>,
    scn: &PyScenario,
    backend: &str,
    closing_radius_mm: f64,
) -> PyResult<Vec<NativeVolume<'py>>> {
    use needleplan::field;
    let backend = parse_backend(backend)?;
    let given = scn.inner.clone();
    let maps = run_detached(py, move || {
        if !(closing_radius_mm.is_finite() && (0.0..=100.0).contains(&closing_radius_mm)) {
            return Err(Error::Param {
                name: "closing_radius_mm",
                msg: format!("must be between 0 and 100, got {closing_radius_mm}"),
            });
        }
        let (scn, vol, own) = given.load_model_grids()?;
        let gpu = needleplan::gpu::select_compute(backend)?;
        let fs = field::compute_fields(&scn, &vol, gpu.as_ref())?;
        let mut out = Vec::new();
        for (c, (name, data)) in fs.names.iter().zip(fs.fields).enumerate() {
            match own.get(c).and_then(Option::as_ref) {
                Some(cg) => out.push((
                    name.clone(),
                    field::edt(&cg.mask, &cg.grid, gpu.as_ref())?,
                    cg.grid.clone(),
                )),
                None => out.push((name.clone(), data, vol.grid.clone())),
            }
        }
        let brain: Vec<bool> = vol
            .data
            .iter()
            .map(|v| !scn.labels.outside.contains(v))
            .collect();
        let depth = field::sulcal_depth(&brain, &vol.grid, closing_radius_mm, gpu.as_ref())?;
        out.push(("sulcal_depth".into(), depth, vol.grid.clone()));
        Ok(out)
    })?;
    Ok(maps
        .into_iter()
        .map(|(n, d, g)| (n, PyArray1::from_vec(py, d), g.dims, affine_rows(&g)))
        .collect())
}

/// Writes a label volume (1-D uint32 in voxel order, x fastest) with a row-major 4×4
/// affine as NIfTI, after checking the grid (dims, finite invertible affine).
#[pyfunction]
fn write_labels(
    py: Python<'_>,
    path: PathBuf,
    data: PyReadonlyArray1<'_, u32>,
    dims: [usize; 3],
    affine: PyReadonlyArray2<'_, f64>,
) -> PyResult<()> {
    let a = affine.as_array();
    if a.shape() != [4, 4] {
        return Err(error_of(
            py,
            "InputError",
            format!("affine: expected a 4×4 array, got shape {:?}", a.shape()),
        ));
    }
    let mut cols = [0.0f64; 16];
    for r in 0..4 {
        for c in 0..4 {
            cols[c * 4 + r] = a[[r, c]];
        }
    }
    let grid = Grid {
        dims,
        world_from_voxel: glam::DMat4::from_cols_array(&cols),
    };
    let bottom = [a[[3, 0]], a[[3, 1]], a[[3, 2]], a[[3, 3]]];
    if bottom != [0.0, 0.0, 0.0, 1.0] {
        return Err(error_of(
            py,
            "InputError",
            format!("affine: the last row must be [0, 0, 0, 1], got {bottom:?}"),
        ));
    }
    grid.validate().map_err(|e| to_py(py, e))?;
    let data = data.as_slice()?.to_vec();
    if data.len() != grid.len() {
        return Err(error_of(
            py,
            "InputError",
            format!("labels: {} values for a {dims:?} grid", data.len()),
        ));
    }
    let vol = LabelVolume { grid, data };
    run_detached(py, move || {
        needleplan::volume::nifti_io::write_labels(&path, &vol)
    })
}

/// `needleplan score` without its files: the `scores.json` document (JSON text) of
/// `trajectories` (name, RAS mm points) beside needleplan's best path from each entry.
#[pyfunction]
fn score(
    py: Python<'_>,
    scn: &PyScenario,
    trajectories: Vec<(String, Vec<[f64; 3]>)>,
) -> PyResult<String> {
    use needleplan::score::{self, input, output};
    let given = scn.inner.clone();
    run_detached(py, move || {
        let ts: Vec<input::Trajectory> = trajectories
            .into_iter()
            .map(|(name, pts)| input::Trajectory {
                name,
                kind: input::Kind::Polyline,
                points: pts.into_iter().map(DVec3::from_array).collect(),
            })
            .collect();
        for t in &ts {
            if t.points.len() < 2 {
                return Err(Error::Input(format!(
                    "trajectory {:?}: needs at least 2 points",
                    t.name
                )));
            }
            if t.points.iter().any(|p| !p.is_finite()) {
                return Err(Error::Input(format!(
                    "trajectory {:?}: points must be finite",
                    t.name
                )));
            }
        }
        let (scn, vol, own) = given.load_model_grids()?;
        let fields = needleplan::field::compute_fields(&scn, &vol, None)?;
        let mut world = needleplan::planner::build_world(&scn, &vol, fields, None)?;
        needleplan::planner::multigrid::attach_own_grids(&mut world, &own, None)?;
        let classes = score::classes_of(&scn, &vol, &world, &own)?;
        score::check_inside(&world, &ts)?;
        let opts = score::ScoreOptions {
            seed: scn.planner.seed,
        };
        let scores = score::score(&world, &classes, &ts, &opts)?;
        let names: Vec<String> = classes.iter().map(|c| c.name.clone()).collect();
        let doc = output::to_json(&scores, &names, world.needle.kappa_max, world.cost.r_c);
        Ok(json_text(&serde_json::json!({
            "scores": doc,
            "markups": output::our_markups(&scores),
        })))
    })
}

/// `needleplan study` into `out` (`--vary` texts as the CLI takes them); returns the
/// study report (JSON text). Runs with the GIL released.
#[pyfunction]
#[pyo3(signature = (scn, varies, out, backend, threads, resume, progress, command_line))]
#[allow(clippy::too_many_arguments)] // one argument per keyword of `needleplan.study`
fn study(
    py: Python<'_>,
    scn: &PyScenario,
    varies: Vec<String>,
    out: PathBuf,
    backend: &str,
    threads: Option<usize>,
    resume: bool,
    progress: bool,
    command_line: Vec<String>,
) -> PyResult<String> {
    use needleplan::study;
    let backend = parse_backend(backend)?;
    check_threads(threads)?;
    let base = scn.inner.clone();
    run_detached(py, move || {
        let vs = varies
            .iter()
            .map(|v| study::Vary::parse(v, &base))
            .collect::<needleplan::Result<Vec<_>>>()?;
        let opts = study::StudyOptions {
            out,
            resume,
            backend,
            progress,
            command_line,
            ..Default::default()
        };
        on_threads(threads, || {
            let rep = study::run_study(&base, &vs, &opts)?;
            Ok(json_text(&serde_json::json!({
                "points_total": rep.points_total,
                "sweeps_run": rep.sweeps_run,
                "sweeps_skipped": rep.sweeps_skipped,
                "finished": rep.rows.is_some(),
                "wall_seconds": rep.wall_seconds,
                "compute_device": rep.compute_device,
            })))
        })
    })
}

/// The Slicer markups document (JSON text) of the best paths of entries `ids` of the
/// finished sweep in `dir`, as in its `best_paths.mrk.json` (every entry when None).
#[pyfunction]
#[pyo3(signature = (dir, ids=None))]
fn best_paths_markups(py: Python<'_>, dir: PathBuf, ids: Option<Vec<usize>>) -> PyResult<String> {
    use needleplan::report::{self, markups};
    run_detached(py, move || {
        let res = needleplan::sweep::results::read_results(&dir)?;
        let paths = report::read_paths(&dir)?;
        let rows: Vec<_> = match &ids {
            None => res.entries.clone(),
            Some(ids) => {
                let mut rows = Vec::with_capacity(ids.len());
                for id in ids {
                    match res.entries.iter().find(|r| r.id == *id) {
                        Some(r) => rows.push(r.clone()),
                        None => {
                            return Err(Error::Input(format!(
                                "entry {id} is not an entry of this sweep"
                            )))
                        }
                    }
                }
                rows
            }
        };
        let by_id = paths.iter().map(|(i, p)| (*i, p)).collect();
        Ok(markups::best_paths_markups(
            &rows,
            &by_id,
            &res.obstacle_classes,
        ))
    })
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyScenario>()?;
    m.add_class::<SweepJob>()?;
    m.add_function(wrap_pyfunction!(sweep_start, m)?)?;
    m.add_function(wrap_pyfunction!(after_sweep, m)?)?;
    m.add_function(wrap_pyfunction!(plan, m)?)?;
    m.add_function(wrap_pyfunction!(fields, m)?)?;
    m.add_function(wrap_pyfunction!(write_labels, m)?)?;
    m.add_function(wrap_pyfunction!(score, m)?)?;
    m.add_function(wrap_pyfunction!(study, m)?)?;
    m.add_function(wrap_pyfunction!(best_paths_markups, m)?)?;
    Ok(())
}
