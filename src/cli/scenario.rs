//! `needleplan scenario`: print the default scenario or check a file.

use anyhow::{bail, Result};

use super::ScenarioArgs;
use needleplan::Scenario;

pub fn run(a: ScenarioArgs) -> Result<()> {
    if a.print_default {
        print!("{}", Scenario::default().to_toml());
        return Ok(());
    }
    if let Some(p) = a.check {
        let s = Scenario::load(&p)?;
        let (_, vol) = s.load_model()?;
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
