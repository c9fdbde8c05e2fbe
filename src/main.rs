//! The `needleplan` binary: parse → validate → run → exit code.

mod cli;

use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::Parser;

use cli::{Cli, Command, FieldsArgs, PhantomArgs, ScenarioArgs, ScenarioOpt};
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
        Command::Fields(a) => cmd_fields(a),
    }
}

/// Loads the scenario named by `--scenario`, or the built-in default.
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

fn cmd_fields(a: FieldsArgs) -> Result<()> {
    use needleplan::field;
    use needleplan::FloatVolume;

    if !(a.closing_radius_mm.is_finite() && (0.0..=100.0).contains(&a.closing_radius_mm)) {
        bail!(
            "--closing-radius-mm must be between 0 and 100, got {}",
            a.closing_radius_mm
        );
    }
    let scn = load_scenario(&a.scenario)?;
    let vol = scn.load_volume().context("loading the label volume")?;
    let gpu = needleplan::gpu::select_compute(a.backend)?;
    match &gpu {
        Some(ctx) => log::info!("distance fields on the GPU: {}", ctx.describe()),
        None => log::info!(
            "distance fields on the CPU ({} threads)",
            rayon::current_num_threads()
        ),
    }
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("creating the output folder {}", a.out.display()))?;
    let t0 = std::time::Instant::now();
    let fields = field::compute_fields(&scn, &vol, gpu.as_ref())?;
    log::info!(
        "{} distance fields in {:.3} s",
        fields.classes(),
        t0.elapsed().as_secs_f64()
    );
    for (name, data) in fields.names.iter().zip(fields.fields) {
        let path = a.out.join(format!("dist_{name}.nii.gz"));
        let fv = FloatVolume {
            grid: vol.grid.clone(),
            data,
        };
        nifti_io::write_float(&path, &fv, &format!("distance to {name} (mm)"))
            .with_context(|| format!("writing {}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    let mut outside = scn.labels.outside.clone();
    outside.sort_unstable();
    let brain: Vec<bool> = vol
        .data
        .iter()
        .map(|v| outside.binary_search(v).is_err())
        .collect();
    let t0 = std::time::Instant::now();
    let depth = field::sulcal_depth(&brain, &vol.grid, a.closing_radius_mm, gpu.as_ref())?;
    log::info!("sulcal depth in {:.3} s", t0.elapsed().as_secs_f64());
    let path = a.out.join("sulcal_depth.nii.gz");
    let fv = FloatVolume {
        grid: vol.grid.clone(),
        data: depth,
    };
    nifti_io::write_float(&path, &fv, "sulcal depth (mm)")
        .with_context(|| format!("writing {}", path.display()))?;
    eprintln!("wrote {}", path.display());
    Ok(())
}
