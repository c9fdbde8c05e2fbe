//! The command line: the clap derive types here, and one file per command, each the
//! thin layer from its arguments to library calls (`run(args)`), with the steps they
//! share in [`common`]. The library knows nothing of this module.

pub mod acpc;
pub mod bench;
pub mod common;
pub mod fields;
pub mod figures;
pub mod merge;
pub mod phantom;
pub mod plan;
pub mod report;
pub mod scenario;
pub mod score;
pub mod study;
pub mod sweep;

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// Plan curved paths for flexible steerable needles (deep brain stimulation).
#[derive(Debug, Parser)]
#[command(name = "needleplan", version, about, propagate_version = true)]
pub struct Cli {
    /// More log output (-v info, -vv debug).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print, check or resolve scenarios.
    Scenario(ScenarioArgs),
    /// Write the built-in brain phantom as a NIfTI label volume.
    Phantom(PhantomArgs),
    /// Exhaustive entry-point search: plan every entry, write results and maps.
    Sweep(SweepArgs),
    /// Join the outputs of `sweep --shard K/N` runs into the files one run writes.
    Merge(MergeArgs),
    /// Compute the distance fields (one per obstacle class) and the sulcal depth.
    Fields(FieldsArgs),
    /// Plan line, curve and RRT* paths from one entry point (Alg. 1).
    Plan(PlanArgs),
    /// Render Fig. 5–8 from a sweep's results (running the sweep if it is missing).
    Figures(FiguresArgs),
    /// Measure every speed figure (EDT, edges, planning, sweep, figures, scaling).
    Bench(BenchArgs),
    /// One sweep per value of varied scenario keys (a grid), on fields computed once;
    /// study.csv and a figure of feasibility against the first key.
    Study(StudyArgs),
    /// Rebuild a sweep's report.html, cortex map meshes and best-path markups.
    Report(ReportArgs),
    /// Score trajectories planned elsewhere (3D Slicer markups or CSV) beside ours.
    Score(ScoreArgs),
    /// Convert between AC-PC and world coordinates with the scenario's fiducials, and
    /// print the scenario's target point in both.
    Acpc(AcpcArgs),
}

/// `needleplan acpc`.
#[derive(Debug, Args)]
pub struct AcpcArgs {
    #[command(flatten)]
    pub scenario: ScenarioOpt,
    /// A point in AC-PC mm to print in world mm (RAS).
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_vec3, allow_hyphen_values = true)]
    pub point: Option<[f64; 3]>,
    /// A point in world mm (RAS) to print in AC-PC mm.
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_vec3, allow_hyphen_values = true)]
    pub world: Option<[f64; 3]>,
}

/// `needleplan score`.
#[derive(Debug, Args)]
pub struct ScoreArgs {
    #[command(flatten)]
    pub scenario: ScenarioOpt,
    /// Trajectories: a 3D Slicer markups file (.mrk.json, lines or curves) or a CSV of
    /// entry and target points or of polylines.
    #[arg(long, value_name = "FILE")]
    pub paths: PathBuf,
    /// Coordinate system of CSV points (markups files name their own).
    #[arg(long, value_name = "RAS|LPS", default_value = "RAS")]
    pub csv_coordinates: String,
    /// RRT* iterations N of our paths (default: the scenario's).
    #[arg(long, value_name = "N")]
    pub iterations: Option<usize>,
    /// Seed of our RRT* runs (default: the scenario's).
    #[arg(long, value_name = "K")]
    pub seed: Option<u64>,
    /// Output folder for scores.csv, scores.json and needleplan_paths.mrk.json
    /// (default: output/<scenario name>/score).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// The map search's cost-to-go field (D17): read from FILE when it exists (refused
    /// when built for another volume, target, obstacles or cost), else built and written
    /// there; a sweep folder's `cost_to_go.bin` serves.
    #[arg(long, value_name = "FILE")]
    pub cost_to_go: Option<PathBuf>,
}

/// `needleplan study`.
#[derive(Debug, Args)]
pub struct StudyArgs {
    #[command(flatten)]
    pub scenario: ScenarioOpt,
    /// A numeric scenario key and its values: `KEY=V1,V2,...` or `KEY=START:STOP:COUNT`
    /// (e.g. `needle.kappa_max=0.005:0.05:10`; `cost.a1` sets a2 = 1 - a1). Several
    /// make a grid, the first slowest; the figure's x axis is the first.
    #[arg(long = "vary", value_name = "KEY=VALUES", required = true)]
    pub vary: Vec<String>,
    /// Output folder: one sweep per point in DIR/KEY=VALUE/, study.csv, study.png
    /// (default: output/<scenario name>/study).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Run only grid points K, K+N, K+2N, ... (0 ≤ K < N), e.g. one Slurm array task.
    #[arg(long, value_name = "K/N", value_parser = parse_shard)]
    pub shard: Option<(usize, usize)>,
    /// Skip finished points and continue unfinished ones.
    #[arg(long)]
    pub resume: bool,
    /// Plan nothing: write study.csv and study.png from the finished points, or fail
    /// naming the points that have not finished (the last job of a Slurm study).
    #[arg(long, conflicts_with_all = ["shard", "resume"])]
    pub collect: bool,
    /// RRT* iterations N of the base scenario (overrides it).
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Global seed of the base scenario (overrides it).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Compute backend for distance fields and edge evaluation (D8).
    #[arg(long, value_enum, default_value_t = needleplan::gpu::Backend::Auto)]
    pub backend: needleplan::gpu::Backend,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Entries stepped together in one lockstep group.
    #[arg(long, default_value_t = 32)]
    pub group: usize,
}

/// `needleplan report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Scenario (default: the one in --from's manifest); checked against the sweep's.
    #[command(flatten)]
    pub scenario: ScenarioOpt,
    /// Folder holding a finished sweep or merge (default: output/<scenario name>/).
    #[arg(long, value_name = "DIR")]
    pub from: Option<PathBuf>,
}

/// `needleplan figures`.
#[derive(Debug, Args)]
pub struct FiguresArgs {
    /// Scenario (default: the one in --from's manifest, else the built-in default).
    #[command(flatten)]
    pub scenario: ScenarioOpt,
    /// Folder holding a sweep's results (a sweep is run into it when none is there;
    /// default: output/<scenario name>).
    #[arg(long)]
    pub from: Option<PathBuf>,
    /// Folder for the PNGs (default: --from).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Size of each panel in pixels.
    #[arg(long, value_name = "WxH", default_value = "1600x1200", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Seeded RRT* trials for Fig. 6.
    #[arg(long, default_value_t = 100)]
    pub trials: usize,
    /// Entry id for Fig. 5 and 6 (default: the cheapest entry whose straight path is blocked).
    #[arg(long)]
    pub entry: Option<usize>,
}

/// Parses `WxH` (each 64..=8192).
fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("{s:?} is not WxH"))?;
    let w: u32 = w
        .trim()
        .parse()
        .map_err(|_| format!("{w:?} is not a number"))?;
    let h: u32 = h
        .trim()
        .parse()
        .map_err(|_| format!("{h:?} is not a number"))?;
    if !(64..=8192).contains(&w) || !(64..=8192).contains(&h) {
        return Err(format!("size {w}x{h}: each side must be 64..8192 pixels"));
    }
    Ok((w, h))
}

/// `needleplan bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    #[command(flatten)]
    pub scenario: ScenarioOpt,
    /// Small sizes (under 30 s): every stage and check runs, timings mean little.
    #[arg(long)]
    pub quick: bool,
    /// Clearance model of the planning and scaling stages (the sweep stage always runs
    /// both models, the edge stage checks both).
    #[arg(long, value_name = "exact|bound", value_parser = parse_clearance)]
    pub clearance: Option<needleplan::scenario::Clearance>,
    /// Where to write the JSON report (default: output/<scenario name>/bench.json).
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Run only this stage.
    #[arg(long, value_parser = ["completeness"])]
    pub only: Option<String>,
}

/// `needleplan fields`.
#[derive(Debug, Args)]
pub struct FieldsArgs {
    #[command(flatten)]
    pub scenario: ScenarioOpt,
    /// Where bulk compute runs (D8).
    #[arg(long, value_enum, default_value_t = needleplan::gpu::Backend::Auto)]
    pub backend: needleplan::gpu::Backend,
    /// Output folder for dist_<class>.nii.gz and sulcal_depth.nii.gz (created if needed;
    /// default: output/<scenario name>/fields).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Radius (mm) of the ball that closes the brain's outer hull for the sulcal depth.
    #[arg(long, default_value_t = 10.0, value_name = "MM")]
    pub closing_radius_mm: f64,
    /// Skip the map search's cost-to-go field (`cost_to_go.bin`, written by default so
    /// that a Slurm array's shards read one field: `sweep --cost-to-go`).
    #[arg(long)]
    pub no_cost_to_go: bool,
}

/// `needleplan plan`.
#[derive(Debug, Args)]
pub struct PlanArgs {
    #[command(flatten)]
    pub scenario: ScenarioOpt,
    /// Entry point in world mm (RAS), e.g. `--entry=-30,10,60`.
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_vec3, allow_hyphen_values = true)]
    pub entry: [f64; 3],
    /// Initial heading (any length); default: toward the target.
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_vec3, allow_hyphen_values = true)]
    pub heading: Option<[f64; 3]>,
    /// Target point in world mm (RAS) for this plan (overrides the scenario's
    /// `target.point` / `target.point_acpc`).
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_vec3, allow_hyphen_values = true, conflicts_with = "target_acpc")]
    pub target: Option<[f64; 3]>,
    /// Target point in AC-PC mm for this plan, through the scenario's fiducials.
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_vec3, allow_hyphen_values = true)]
    pub target_acpc: Option<[f64; 3]>,
    /// Clearance model (overrides the scenario's `cost.clearance`): `exact` (D2) or
    /// `bound` (the trilinear bound alone, the fast approximate baseline).
    #[arg(long, value_name = "exact|bound", value_parser = parse_clearance)]
    pub clearance: Option<needleplan::scenario::Clearance>,
    /// RRT* iterations N (default: the scenario's).
    #[arg(long, value_name = "N")]
    pub iterations: Option<usize>,
    /// Most RRT* iterations of an entry without a solution after N (D14; default: the
    /// scenario's). `--iterations N --max-iterations N` is the paper's fixed budget.
    #[arg(long, value_name = "M")]
    pub max_iterations: Option<usize>,
    /// Planning method (overrides the scenario's `planner.method`): `map`, the map
    /// search of D17 (the default), or `paper`, Alg. 1 with RRT* per entry.
    #[arg(long, value_name = "map|paper", value_parser = parse_method)]
    pub method: Option<needleplan::scenario::PlanMethod>,
    /// Seed of the RRT* sampler (default: the scenario's).
    #[arg(long, value_name = "K")]
    pub seed: Option<u64>,
    /// Output folder for path.json and path.mrk.json (default: output/<scenario name>/plan).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// The map search's cost-to-go field (D17): read from FILE when it exists (refused
    /// when built for another volume, target, obstacles or cost), else built and written
    /// there (default for a sweep: `cost_to_go.bin` in --out, read back by --resume).
    #[arg(long, value_name = "FILE")]
    pub cost_to_go: Option<PathBuf>,
    /// A sweep folder of this scenario holding this entry (refused for another
    /// scenario): its heading and field are used, and its map path, evaluated again,
    /// stands for the map search when it is cheaper (the neighbour exchange of D17 can
    /// give an entry a path its own search does not find).
    #[arg(long, value_name = "DIR")]
    pub from: Option<PathBuf>,
}

/// Parses `X,Y,Z` into three finite numbers.
pub fn parse_vec3(s: &str) -> Result<[f64; 3], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!("expected X,Y,Z, got {s:?}"));
    }
    let mut v = [0.0; 3];
    for (o, p) in v.iter_mut().zip(&parts) {
        *o = p.parse::<f64>().map_err(|e| format!("{p:?}: {e}"))?;
        if !o.is_finite() {
            return Err(format!("{p:?} is not finite"));
        }
    }
    Ok(v)
}

/// `needleplan sweep`.
#[derive(Debug, Args)]
pub struct SweepArgs {
    #[command(flatten)]
    pub scenario: ScenarioOpt,
    /// Compute backend for distance fields and edge evaluation (D8).
    #[arg(long, value_enum, default_value_t = needleplan::gpu::Backend::Auto)]
    pub backend: needleplan::gpu::Backend,
    /// Clearance model (overrides the scenario's `cost.clearance`): `exact` (D2) or
    /// `bound` (the trilinear bound alone, the fast approximate baseline).
    #[arg(long, value_name = "exact|bound", value_parser = parse_clearance)]
    pub clearance: Option<needleplan::scenario::Clearance>,
    /// RRT* iterations N (overrides the scenario).
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Most RRT* iterations of an entry without a solution after N (D14; overrides the
    /// scenario). `--iterations N --max-iterations N` is the paper's fixed budget.
    #[arg(long, value_name = "M")]
    pub max_iterations: Option<usize>,
    /// Planning method (overrides the scenario's `planner.method`): `map`, the map
    /// search of D17 (the default), or `paper`, Alg. 1 with RRT* per entry.
    #[arg(long, value_name = "map|paper", value_parser = parse_method)]
    pub method: Option<needleplan::scenario::PlanMethod>,
    /// Global seed (overrides the scenario).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output directory (default: output/<scenario name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue an interrupted run in --out without redoing finished entries.
    #[arg(long)]
    pub resume: bool,
    /// Plan only shard K of N (0 ≤ K < N): the entries whose id ≡ K mod N.
    #[arg(long, value_name = "K/N", value_parser = parse_shard)]
    pub shard: Option<(usize, usize)>,
    /// Do not render Fig. 7 and 8 at the end.
    #[arg(long)]
    pub no_figures: bool,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Entries stepped together in one lockstep group (one edge batch per round).
    #[arg(long, default_value_t = 32)]
    pub group: usize,
    /// Stop after planning this many entries, as if killed (for testing --resume).
    #[arg(long, hide = true)]
    pub stop_after: Option<usize>,
    /// The map search's cost-to-go field (D17): read from FILE when it exists (refused
    /// when built for another volume, target, obstacles or cost), else built and written
    /// there (default for a sweep: `cost_to_go.bin` in --out, read back by --resume).
    #[arg(long, value_name = "FILE")]
    pub cost_to_go: Option<PathBuf>,
}

/// `needleplan merge`.
#[derive(Debug, Args)]
pub struct MergeArgs {
    /// Output directory of the merged results (default: output/<scenario name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The shard output directories.
    #[arg(required = true)]
    pub shards: Vec<PathBuf>,
    /// Do not render Fig. 7 and 8.
    #[arg(long)]
    pub no_figures: bool,
}

/// Parses `exact` or `bound`.
fn parse_method(s: &str) -> Result<needleplan::scenario::PlanMethod, String> {
    needleplan::scenario::PlanMethod::parse(s)
        .ok_or_else(|| format!("{s:?} is not a planning method (map or paper)"))
}

fn parse_clearance(s: &str) -> Result<needleplan::scenario::Clearance, String> {
    needleplan::scenario::Clearance::parse(s)
        .ok_or_else(|| format!("{s:?} is not a clearance model (exact or bound)"))
}

/// Parses `K/N`.
fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (k, n) = s
        .split_once('/')
        .ok_or_else(|| format!("{s:?} is not K/N"))?;
    let k: usize = k
        .trim()
        .parse()
        .map_err(|_| format!("{k:?} is not a number"))?;
    let n: usize = n
        .trim()
        .parse()
        .map_err(|_| format!("{n:?} is not a number"))?;
    if n == 0 || k >= n {
        return Err(format!("shard {k}/{n}: need 0 ≤ K < N"));
    }
    Ok((k, n))
}

/// `needleplan scenario`.
#[derive(Debug, Args)]
pub struct ScenarioArgs {
    /// Print the built-in default scenario as TOML.
    #[arg(long, conflicts_with = "check")]
    pub print_default: bool,
    /// Validate a scenario file (and its volume) and print it with all defaults filled in.
    #[arg(long, value_name = "FILE")]
    pub check: Option<PathBuf>,
}

/// `needleplan phantom`.
#[derive(Debug, Args)]
pub struct PhantomArgs {
    /// Output file (.nii or .nii.gz).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Voxel size in mm.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(1..=2))]
    pub resolution: u8,
}

/// Options shared by subcommands that read a scenario.
#[derive(Debug, Args, Clone)]
pub struct ScenarioOpt {
    /// Scenario file (TOML); the built-in default (phantom, STN left) when absent.
    #[arg(long, short = 's', value_name = "FILE")]
    pub scenario: Option<PathBuf>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn verify_cli() {
        Cli::command().debug_assert();
    }

    #[test]
    fn vec3_parsing() {
        assert_eq!(parse_vec3("-1, 2.5,3").unwrap(), [-1.0, 2.5, 3.0]);
        assert!(parse_vec3("1,2").is_err());
        assert!(parse_vec3("1,2,nan").is_err());
        assert!(parse_vec3("1,x,3").is_err());
    }

    #[test]
    fn size_parsing() {
        assert_eq!(parse_size("1600x1200").unwrap(), (1600, 1200));
        assert!(parse_size("10x10").is_err());
        assert!(parse_size("1600").is_err());
    }

    #[test]
    fn shard_parsing() {
        assert_eq!(parse_shard("2/4").unwrap(), (2, 4));
        assert!(parse_shard("4/4").is_err());
        assert!(parse_shard("1/0").is_err());
        assert!(parse_shard("a/2").is_err());
    }
}
