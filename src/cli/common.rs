//! The steps several commands share, written once: loading the scenario and applying
//! the planner flags over it, the default output folder, an output folder's lock and
//! manifest, the thread count, and reporting the files written.

use anyhow::{bail, Context, Result};

use super::ScenarioOpt;
use needleplan::scenario::{Clearance, PlanMethod};
use needleplan::Scenario;

/// Loads the scenario named by `--scenario`, or the built-in default.
pub fn load_scenario(opt: &ScenarioOpt) -> Result<Scenario> {
    match &opt.scenario {
        Some(p) => Ok(Scenario::load(p)?),
        None => Ok(Scenario::default()),
    }
}

/// The planner flags of a command (`--clearance`, `--iterations`, `--max-iterations`,
/// `--seed`), each overriding the scenario's value when given.
#[derive(Clone, Copy, Debug)]
pub struct Overrides {
    clearance: Option<Clearance>,
    iterations: Option<usize>,
    max_iterations: Option<usize>,
    seed: Option<u64>,
    method: Option<PlanMethod>,
}

impl Overrides {
    /// The flags as given (`None`: the command has no such flag, or it was not given).
    pub fn new(
        clearance: Option<Clearance>,
        iterations: Option<usize>,
        max_iterations: Option<usize>,
        seed: Option<u64>,
    ) -> Self {
        Overrides {
            clearance,
            iterations,
            max_iterations,
            seed,
            method: None,
        }
    }

    /// With `--method` (`map` or `paper`) when given.
    pub fn method(mut self, method: Option<PlanMethod>) -> Self {
        self.method = method;
        self
    }
}

/// Loads the scenario named by `opt` (see [`load_scenario`]), applies `o` over it and
/// validates the result.
pub fn scenario_with(opt: &ScenarioOpt, o: Overrides) -> Result<Scenario> {
    let mut scn = load_scenario(opt)?;
    if let Some(c) = o.clearance {
        scn.cost.clearance = c;
    }
    if let Some(n) = o.iterations {
        scn.planner.iterations = n;
    }
    if let Some(n) = o.max_iterations {
        scn.planner.max_iterations = n;
    }
    if let Some(s) = o.seed {
        scn.planner.seed = s;
    }
    if let Some(m) = o.method {
        scn.planner.method = m;
    }
    scn.validate()?;
    Ok(scn)
}

/// Refuses a scenario with `[[targets]]` in a command that plans to one target.
pub fn one_target(scn: &Scenario, command: &str) -> Result<()> {
    if !scn.targets.is_empty() {
        bail!(
            "{command}: scenario {:?} has [[targets]]; use `sweep`, or pass a sweep folder of one target (OUT/<target>/), or a scenario with one [target]",
            scn.name
        );
    }
    Ok(())
}

/// `--out` if given, else `output/<scenario name>/` joined with `sub` (may be empty).
pub fn out_or_default(
    out: Option<std::path::PathBuf>,
    scn: &Scenario,
    sub: &str,
) -> Result<std::path::PathBuf> {
    match out {
        Some(o) => Ok(o),
        None => Ok(default_output_dir(scn)?.join(sub)),
    }
}

pub fn default_output_dir(scn: &Scenario) -> Result<std::path::PathBuf> {
    Ok(needleplan::sweep::manifest::default_output_dir(scn)?)
}

/// Creates the output folder `dir`, locks it against a second run writing into it at
/// once and starts its manifest (written now, finished by [`finish_output`]).
pub fn start_output(
    dir: &std::path::Path,
    subcommand: &str,
    scn: &Scenario,
    backend: needleplan::gpu::Backend,
    device: &str,
) -> Result<(
    needleplan::sweep::manifest::DirLock,
    needleplan::sweep::Manifest,
)> {
    std::fs::create_dir_all(dir)
        .map_err(|e| needleplan::Error::Io {
            path: dir.to_path_buf(),
            cause: e,
        })
        .context("creating the output folder")?;
    let lock = needleplan::sweep::manifest::DirLock::acquire(dir)?;
    let m = needleplan::sweep::Manifest::start(
        subcommand,
        scn,
        backend,
        device,
        std::env::args().collect(),
    )?;
    m.write(dir)?;
    Ok((lock, m))
}

/// Completes and rewrites the manifest of a finished run in `dir`.
pub fn finish_output(
    dir: &std::path::Path,
    mut m: needleplan::sweep::Manifest,
    t0: std::time::Instant,
) -> Result<()> {
    m.finish(t0.elapsed().as_secs_f64());
    m.write(dir)?;
    Ok(())
}

pub fn set_threads(threads: Option<usize>) -> Result<()> {
    if let Some(n) = threads {
        if n == 0 {
            bail!("--threads must be at least 1");
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .context("setting the thread count")?;
    }
    Ok(())
}

/// The scenario a reader of a sweep folder was given (`-s`, if any) and the folder it
/// reads: `--from`, else that scenario's default folder, else the built-in default's.
pub fn given_and_from(
    scenario: &ScenarioOpt,
    from: &Option<std::path::PathBuf>,
) -> Result<(Option<Scenario>, std::path::PathBuf)> {
    let given = match &scenario.scenario {
        Some(p) => Some(Scenario::load(p)?),
        None => None,
    };
    let from = match (from, &given) {
        (Some(f), _) => f.clone(),
        (None, Some(s)) => default_output_dir(s)?,
        (None, None) => default_output_dir(&Scenario::default())?,
    };
    Ok((given, from))
}

pub fn report_written(w: &[needleplan::render::figures::from_sweep::Written]) {
    for f in w {
        eprintln!("wrote {} ({:.2} s)", f.path.display(), f.seconds);
        if let Some(n) = &f.note {
            eprintln!("  {n}");
        }
    }
}

/// A sweep's summary as `sweep` and `merge` print it: the lines of
/// [`needleplan::sweep::Summary`]'s `Display`, with the map search's count
/// (`feasible_map` of `summary.json`) beside RRT*'s when those lines lack it.
pub fn summary_text(s: &needleplan::sweep::Summary) -> String {
    let text = s.to_string();
    if text.contains("feasible, map search") {
        return text;
    }
    let pct = if s.entries == 0 {
        0.0
    } else {
        100.0 * s.feasible_map as f64 / s.entries as f64
    };
    let map = format!("feasible, map search:     {} ({pct:.1} %)", s.feasible_map);
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let at = lines
        .iter()
        .position(|l| l.starts_with("feasible, RRT*"))
        .map_or(lines.len(), |i| i + 1);
    lines.insert(at, map);
    lines.join("\n")
}
