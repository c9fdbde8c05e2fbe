//! Provenance of an output folder: its manifest (what produced it, enough to reproduce
//! it), the run info of a sweep (`run_info.json`: machine, entry filters, wall time)
//! and the lock that keeps two runs from writing into one folder at once. The sweep
//! writes all three; `report` only reads them.

use std::io::Read;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::error::{Error, Result};
use crate::scenario::Scenario;
use crate::sweep::entries::FilterReport;
use crate::sweep::results::{self, write_atomic};

/// An input file and its checksum.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InputFile {
    pub path: String,
    pub sha256: String,
}

/// What produced an output directory, enough to reproduce it exactly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub needleplan_version: String,
    /// The subcommand that wrote the folder (`sweep`, `fields`, `plan`, `merge`).
    #[serde(default)]
    pub subcommand: Option<String>,
    /// Identifies scenario + inputs + seed + version: shards and resumed runs must match.
    pub fingerprint: String,
    pub scenario_name: String,
    /// The scenario as resolved, every default included (TOML).
    pub scenario: String,
    /// The folder the scenario's relative paths resolve from (absolute).
    pub scenario_dir: String,
    pub inputs: Vec<InputFile>,
    pub seed: u64,
    pub iterations: usize,
    pub backend: String,
    pub compute_device: String,
    pub command_line: Vec<String>,
    /// `[k, n]` for shard k of n (0-based), absent for a whole run.
    pub shard: Option<[usize; 2]>,
    pub entries_total: usize,
    pub entries_planned: usize,
    pub started_utc: String,
    pub finished_utc: Option<String>,
    pub wall_seconds: Option<f64>,
}

/// SHA-256 of a file, hex.
pub fn sha256_file(path: &Path) -> Result<String> {
    let mut f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = f.read(&mut buf).map_err(|e| Error::io(path, e))?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(hex(&h.finalize()))
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// The input files a scenario reads, with checksums.
pub fn scenario_inputs(scn: &Scenario) -> Result<Vec<InputFile>> {
    let mut paths = Vec::new();
    if !scn.uses_phantom() && !scn.volume.path.is_empty() {
        paths.push(scn.volume.path.clone());
    }
    if let Some(t1) = &scn.volume.t1 {
        paths.push(t1.clone());
    }
    if let Some(g) = &scn.volume.grid {
        paths.push(g.clone());
    }
    for m in [
        &scn.volume.brain,
        &scn.target.mask,
        &scn.entry.sulcus_mask,
        &scn.entry.region_mask,
        &scn.entry.no_entry_mask,
    ]
    .into_iter()
    .flatten()
    .chain(scn.labels.obstacles.iter().flat_map(|o| o.masks.iter()))
    {
        paths.push(m.path.clone());
    }
    paths
        .into_iter()
        .map(|p| {
            let full = scn.resolve(&p);
            let full = std::fs::canonicalize(&full).unwrap_or(full);
            Ok(InputFile {
                sha256: sha256_file(&full)?,
                path: full.display().to_string(),
            })
        })
        .collect()
}

/// The fingerprint of a run's inputs: version, resolved scenario and input checksums.
pub fn fingerprint(scn: &Scenario, inputs: &[InputFile]) -> String {
    let mut h = Sha256::new();
    h.update(env!("CARGO_PKG_VERSION").as_bytes());
    h.update(scn.to_toml().as_bytes());
    for i in inputs {
        h.update(i.sha256.as_bytes());
    }
    hex(&h.finalize())[..16].to_string()
}

/// The folder a command writes to when no `--out` is given: `output/<scenario name>/`
/// (relative to the working folder), so that runs of different scenarios never share one.
/// Fails when the scenario's name cannot be one folder name.
pub fn default_output_dir(scn: &Scenario) -> Result<PathBuf> {
    let n = scn.name.as_str();
    let ok = !n.is_empty()
        && n != "."
        && n != ".."
        && n.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.' | '+'));
    if !ok {
        return Err(Error::Input(format!(
            "scenario name {n:?} cannot name the default output folder (use letters, digits, '-', '_', '.', '+'); pass --out"
        )));
    }
    Ok(Path::new("output").join(n))
}

/// The scenario a sweep in `dir` was run with, read back from its `manifest.json`
/// (with the seed and iteration count it ran with, and paths resolving as they did).
pub fn scenario_of_run(dir: &Path) -> Result<Scenario> {
    let m = Manifest::read(dir)?;
    Scenario::from_toml(&m.scenario, Path::new(&m.scenario_dir))
        .map_err(|e| Error::Input(format!("{}: the manifest's scenario: {e}", dir.display())))
}

/// Provenance check for every command that reads a sweep's results: the sweep in
/// `dir` must have been made from `scn` (same fingerprint: version, resolved scenario,
/// input checksums). On a mismatch it fails with one line naming both scenarios.
///
/// `--seed` and `--iterations` given to `sweep` are part of the fingerprint; when they
/// are the only difference, the returned scenario is `scn` with the sweep's seed and
/// iteration count (so that re-planned figures match the results). Otherwise it is `scn`.
pub fn check_provenance(dir: &Path, scn: &Scenario) -> Result<Scenario> {
    let m = Manifest::read(dir)?;
    let inputs = scenario_inputs(scn)?;
    if fingerprint(scn, &inputs) == m.fingerprint {
        return Ok(scn.clone());
    }
    let mut adjusted = scn.clone();
    adjusted.planner.seed = m.seed;
    adjusted.planner.iterations = m.iterations;
    if fingerprint(&adjusted, &inputs) == m.fingerprint {
        return Ok(adjusted);
    }
    let why = if m.needleplan_version != env!("CARGO_PKG_VERSION") {
        format!(
            "it was made by needleplan {}, this is {}",
            m.needleplan_version,
            env!("CARGO_PKG_VERSION")
        )
    } else if m.scenario_name == scn.name {
        "same name, different settings or input files".to_string()
    } else {
        "different scenarios".to_string()
    };
    Err(Error::Input(format!(
        "{} holds a sweep of scenario {:?} (fingerprint {}), not of the given scenario {:?} (fingerprint {}): {why}; run the sweep for {:?}, or leave out -s to use the sweep's own scenario",
        dir.display(),
        m.scenario_name,
        m.fingerprint,
        scn.name,
        fingerprint(scn, &inputs),
        scn.name
    )))
}

/// Current UTC time as `YYYY-MM-DDTHH:MM:SSZ`.
pub fn now_utc() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = if m <= 2 { y + 1 } else { y };
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60
    )
}

impl Manifest {
    /// A manifest of a run of `subcommand` on `scn` that starts now: version, resolved
    /// scenario, input checksums, seed, backend and device, command line, start time.
    /// Entry counts and the shard are left for the caller (0 and none).
    pub fn start(
        subcommand: &str,
        scn: &Scenario,
        backend: crate::gpu::Backend,
        compute_device: &str,
        command_line: Vec<String>,
    ) -> Result<Manifest> {
        let started_utc = now_utc();
        let inputs = scenario_inputs(scn)?;
        Ok(Manifest {
            needleplan_version: env!("CARGO_PKG_VERSION").to_string(),
            subcommand: Some(subcommand.to_string()),
            fingerprint: fingerprint(scn, &inputs),
            scenario_name: scn.name.clone(),
            scenario: scn.to_toml(),
            scenario_dir: std::fs::canonicalize(&scn.base_dir)
                .unwrap_or_else(|_| scn.base_dir.clone())
                .display()
                .to_string(),
            inputs,
            seed: scn.planner.seed,
            iterations: scn.planner.iterations,
            backend: format!("{backend:?}").to_lowercase(),
            compute_device: compute_device.to_string(),
            command_line,
            shard: None,
            entries_total: 0,
            entries_planned: 0,
            started_utc,
            finished_utc: None,
            wall_seconds: None,
        })
    }

    /// Marks the run finished now, `wall_seconds` after it started.
    pub fn finish(&mut self, wall_seconds: f64) {
        self.finished_utc = Some(now_utc());
        self.wall_seconds = Some(wall_seconds);
    }

    /// Reads `manifest.json` from a directory.
    pub fn read(dir: &Path) -> Result<Manifest> {
        let p = dir.join("manifest.json");
        let text = std::fs::read_to_string(&p).map_err(|e| Error::io(&p, e))?;
        serde_json::from_str(&text).map_err(|e| Error::Input(format!("{}: {e}", p.display())))
    }

    /// Writes `manifest.json` atomically.
    pub fn write(&self, dir: &Path) -> Result<()> {
        super::results::write_atomic(
            &dir.join("manifest.json"),
            super::results::pretty(self).as_bytes(),
        )
    }
}

/// An exclusive lock on an output directory, released on drop.
#[derive(Debug)]
pub struct DirLock {
    path: PathBuf,
}

impl DirLock {
    /// Takes the lock, or fails naming the process that holds it. A lock left by a
    /// process that no longer exists is taken over.
    pub fn acquire(dir: &Path) -> Result<DirLock> {
        let path = dir.join(".needleplan.lock");
        for _ in 0..2 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    use std::io::Write;
                    let _ = writeln!(f, "{}", std::process::id());
                    return Ok(DirLock { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let pid = std::fs::read_to_string(&path)
                        .ok()
                        .and_then(|s| s.trim().parse::<u32>().ok());
                    let alive = pid.is_some_and(|p| Path::new(&format!("/proc/{p}")).exists());
                    if alive {
                        return Err(Error::Input(format!(
                            "{} is in use by another needleplan run (pid {}); wait for it or choose another --out",
                            dir.display(),
                            pid.unwrap_or(0)
                        )));
                    }
                    let _ = std::fs::remove_file(&path);
                }
                Err(e) => return Err(Error::io(&path, e)),
            }
        }
        Err(Error::Input(format!("cannot lock {}", dir.display())))
    }
}

impl Drop for DirLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Where and on what a run (or each shard of it) ran.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunInfo {
    /// Host name, CPU model and logical cores.
    pub machine: String,
    pub filters: Option<FilterReport>,
    pub wall_seconds: Option<f64>,
    /// For a merged run: one line per shard (`shard k/n: machine, wall time`).
    #[serde(default)]
    pub shards: Vec<String>,
    /// Wall time (s) of each stage of the run, in order (prepare, plan, exchange,
    /// profiles, write, maps; a stage that did not run is left out).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub stage_seconds: Vec<(String, f64)>,
}

/// Machine, entry filters and wall time of the run that wrote a folder.
pub const RUN_INFO: &str = "run_info.json";

/// Host name, CPU model and logical cores of this machine.
pub fn machine() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "unknown host".into());
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    format!(
        "{host}: {cpu}, {cores} logical cores, {}",
        std::env::consts::OS
    )
}

/// Writes `run_info.json`.
pub fn write_run_info(dir: &Path, info: &RunInfo) -> Result<()> {
    write_atomic(&dir.join(RUN_INFO), results::pretty(info).as_bytes())
}

/// Reads `run_info.json`, if there is one.
pub fn read_run_info(dir: &Path) -> Result<Option<RunInfo>> {
    let p = dir.join(RUN_INFO);
    if !p.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&p).map_err(|e| Error::io(&p, e))?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| Error::Input(format!("{}: {e}", p.display())))
}

/// The run info of a merge: the first shard's filters (all shards share the entries),
/// and one line per shard.
pub fn merged_run_info(shards: &[(PathBuf, Manifest)]) -> Result<RunInfo> {
    let mut out = RunInfo {
        machine: machine(),
        ..RunInfo::default()
    };
    for (d, m) in shards {
        let info = read_run_info(d)?;
        let k = m.shard.map_or("?".to_string(), |[k, n]| format!("{k}/{n}"));
        let wall = m
            .wall_seconds
            .map_or("–".to_string(), |w| format!("{w:.2} s"));
        let mach = info
            .as_ref()
            .map_or("machine not recorded", |i| i.machine.as_str());
        out.shards
            .push(format!("shard {k}: {wall} on {mach}, {}", m.compute_device));
        if out.filters.is_none() {
            out.filters = info.and_then(|i| i.filters);
        }
    }
    Ok(out)
}
