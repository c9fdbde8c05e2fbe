//! needleplan: curved-path planning for flexible, steerable needles in deep brain
//! stimulation, after Hong et al., "3D path planning for flexible needle steering in
//! neurosurgery". See `DESIGN.md` in the shared folder for the decisions D1–D16, and
//! `ARCHITECTURE.md` at the repository root for the layers, the data flow of a sweep,
//! the invariants and where to add things.
//!
//! Data flow: label volume → [`scenario::Scenario`] → distance fields ([`field`]) →
//! entry points → planners → results → figures.

pub mod atomic;
pub mod bench;
pub mod cost;
pub mod error;
pub mod field;
pub mod geometry;
pub mod gpu;
pub mod idle;
pub mod planner;
pub mod render;
pub mod report;
pub mod scenario;
pub mod score;
pub mod study;
pub mod sweep;
pub mod volume;

/// The glue from sweep results to the figure painters, at its former path.
pub use render::figures::from_sweep as scenario_figures;

pub use error::{Error, Result};
pub use scenario::Scenario;
pub use volume::{FloatVolume, Grid, LabelVolume, Volume};
