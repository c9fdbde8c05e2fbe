//! Command-line interface types (clap derive). `main.rs` turns these into checked
//! configurations before any work starts.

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
    /// Compute the distance fields (one per obstacle class) and the sulcal depth.
    Fields(FieldsArgs),
}

/// `needleplan fields`.
#[derive(Debug, Args)]
pub struct FieldsArgs {
    #[command(flatten)]
    pub scenario: ScenarioOpt,
    /// Where bulk compute runs (D8).
    #[arg(long, value_enum, default_value_t = needleplan::gpu::Backend::Auto)]
    pub backend: needleplan::gpu::Backend,
    /// Output folder for dist_<class>.nii.gz and sulcal_depth.nii.gz (created if needed).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Radius (mm) of the ball that closes the brain's outer hull for the sulcal depth.
    #[arg(long, default_value_t = 10.0, value_name = "MM")]
    pub closing_radius_mm: f64,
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
}
