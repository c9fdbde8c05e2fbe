//! `needleplan phantom`: write the built-in phantom as NIfTI.

use anyhow::Result;

use super::PhantomArgs;
use needleplan::volume::{nifti_io, phantom};

pub fn run(a: PhantomArgs) -> Result<()> {
    let vol = phantom::generate(a.resolution as f64);
    nifti_io::write_labels(&a.out, &vol)?;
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
