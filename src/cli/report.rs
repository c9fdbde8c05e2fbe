//! `needleplan report`: rebuild a finished sweep's report and exports.

use anyhow::{bail, Result};

use super::common::given_and_from;
use super::sweep::after_sweep;
use super::ReportArgs;

pub fn run(a: ReportArgs) -> Result<()> {
    use needleplan::sweep::manifest::{check_provenance, scenario_of_run};
    let (given, from) = given_and_from(&a.scenario, &a.from)?;
    if !from.join("results.json").exists() {
        bail!(
            "{} holds no finished sweep (no results.json); run `needleplan sweep` first or pass its folder with --from",
            from.display()
        );
    }
    // The scenario given must be the sweep's; without one, the sweep's own.
    let scn = match given {
        Some(s) => check_provenance(&from, &s)?,
        None => scenario_of_run(&from)?,
    };
    after_sweep(&scn, &from, false)
}
