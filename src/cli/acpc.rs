//! `needleplan acpc`: AC-PC ↔ world coordinates with the scenario's fiducials, so a user
//! can check a target given in AC-PC mm before planning to it.

use anyhow::{bail, Result};
use glam::DVec3;

use super::common::load_scenario;
use super::AcpcArgs;

fn mm(v: DVec3) -> String {
    format!("({:.3}, {:.3}, {:.3})", v.x, v.y, v.z)
}

pub fn run(a: AcpcArgs) -> Result<()> {
    let scn = load_scenario(&a.scenario)?;
    scn.validate()?;
    let frame = scn.acpc_frame()?;
    let target = scn.target_point()?;
    if frame.is_none() && (a.point.is_some() || a.world.is_some()) {
        bail!("the scenario has no AC-PC fiducials (target.acpc or target.acpc_markups)");
    }
    if let Some(f) = frame {
        println!(
            "AC-PC frame: origin {} mm, x (right) {}, y (anterior) {}, z (superior) {}",
            mm(f.origin),
            mm(f.x),
            mm(f.y),
            mm(f.z)
        );
        if let Some(p) = a.point {
            let p = DVec3::from_array(p);
            println!("AC-PC {} mm = world {} mm (RAS)", mm(p), mm(f.to_world(p)));
        }
        if let Some(w) = a.world {
            let w = DVec3::from_array(w);
            println!("world {} mm (RAS) = AC-PC {} mm", mm(w), mm(f.to_acpc(w)));
        }
    }
    match (target, frame) {
        (Some(t), Some(f)) => println!(
            "target point: world {} mm (RAS) = AC-PC {} mm",
            mm(t),
            mm(f.to_acpc(t))
        ),
        (Some(t), None) => println!("target point: world {} mm (RAS)", mm(t)),
        (None, _) => println!("target: the label region (no target point)"),
    }
    Ok(())
}
