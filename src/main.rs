//! The `needleplan` binary: parse → validate → run → exit code.

mod cli;

use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::Parser;

use cli::{Cli, Command, PhantomArgs, ScenarioArgs, ScenarioOpt};
use needleplan::volume::{nifti_io, phantom};
use needleplan::Scenario;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let level = match cli.verbose {
        0 => "warn",
        1 => "info",
        _ => "debug",
    };
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or(level))
        .format_timestamp(None)
        .init();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Scenario(a) => cmd_scenario(a),
        Command::Phantom(a) => cmd_phantom(a),
    }
}

/// Loads the scenario named by `--scenario`, or the built-in default.
#[allow(dead_code, reason = "used by the planning subcommands")]
fn load_scenario(opt: &ScenarioOpt) -> Result<Scenario> {
    match &opt.scenario {
        Some(p) => Ok(Scenario::load(p)?),
        None => Ok(Scenario::default()),
    }
}

fn cmd_scenario(a: ScenarioArgs) -> Result<()> {
    if a.print_default {
        print!("{}", Scenario::default().to_toml());
        return Ok(());
    }
    if let Some(p) = a.check {
        let s = Scenario::load(&p)?;
        let vol = s.load_volume()?;
        eprintln!(
            "{}: ok ({}×{}×{} voxels)",
            p.display(),
            vol.grid.dims[0],
            vol.grid.dims[1],
            vol.grid.dims[2]
        );
        print!("{}", s.to_toml());
        return Ok(());
    }
    bail!("nothing to do: pass --print-default or --check FILE")
}

fn cmd_phantom(a: PhantomArgs) -> Result<()> {
    let vol = phantom::generate(a.resolution as f64);
    nifti_io::write_labels(&a.out, &vol)
        .with_context(|| format!("writing the phantom to {}", a.out.display()))?;
    eprintln!(
        "wrote {} ({}×{}×{} voxels of {} mm)",
        a.out.display(),
        vol.grid.dims[0],
        vol.grid.dims[1],
        vol.grid.dims[2],
        a.resolution
    );
    Ok(())
}
