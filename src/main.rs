//! The `needleplan` binary: parse, dispatch to the command's module in [`cli`], and
//! map errors to the exit code.

mod cli;

use std::process::ExitCode;

use clap::Parser;

use cli::{Cli, Command};

fn main() -> ExitCode {
    // Before any thread starts (see gpu::headless_runtime_dir).
    needleplan::gpu::headless_runtime_dir();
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

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Scenario(a) => cli::scenario::run(a),
        Command::Phantom(a) => cli::phantom::run(a),
        Command::Sweep(a) => cli::sweep::run(a),
        Command::Merge(a) => cli::merge::run(a),
        Command::Fields(a) => cli::fields::run(a),
        Command::Plan(a) => cli::plan::run(a),
        Command::Figures(a) => cli::figures::run(a),
        Command::Bench(a) => cli::bench::run(a),
        Command::Study(a) => cli::study::run(a),
        Command::Report(a) => cli::report::run(a),
        Command::Score(a) => cli::score::run(a),
        Command::Acpc(a) => cli::acpc::run(a),
    }
}
