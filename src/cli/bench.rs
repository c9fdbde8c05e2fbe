//! `needleplan bench`: the speed figures and the agreement checks.

use anyhow::{bail, Context, Result};

use super::common::{default_output_dir, one_target, scenario_with, Overrides};
use super::BenchArgs;

pub fn run(a: BenchArgs) -> Result<()> {
    let scn = scenario_with(&a.scenario, Overrides::new(a.clearance, None, None, None))?;
    let json = match a.json {
        Some(j) => j,
        None => default_output_dir(&scn)?.join("bench.json"),
    };
    one_target(&scn, "bench")?;
    let gpu = match needleplan::gpu::GpuContext::new(false) {
        Ok(c) => Some(c),
        Err(e) => {
            eprintln!("no GPU adapter ({e}): GPU stages are skipped");
            None
        }
    };
    let opts = needleplan::bench::BenchOptions {
        quick: a.quick,
        only: a.only.clone(),
        ..Default::default()
    };
    let rep = needleplan::bench::run(&scn, gpu.as_ref(), &opts)
        .with_context(|| format!("benchmark of scenario {:?}", scn.name))?;
    print!("{}", rep.table());
    if let Some(dir) = json.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let text = serde_json::to_string_pretty(&serde_json::Value::Object(rep.json))?;
    needleplan::sweep::results::write_atomic(&json, text.as_bytes())?;
    eprintln!("wrote {}", json.display());
    if !rep.failed_checks.is_empty() {
        bail!("agreement checks failed: {}", rep.failed_checks.join(", "));
    }
    Ok(())
}
