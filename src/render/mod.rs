//! Offscreen rendering and the paper's figures (D11): surface meshes from masks,
//! a wgpu mesh renderer, colour maps, text and annotation, and the figure painters.
//!
//! Typical use (see `examples/figures.rs` for a complete run on the MNI brain):
//! build the cortex once with [`smooth::smooth_surface`] (surface nets, Taubin
//! smoothing and normals from a smoothed signed distance) on the brain mask, create one [`Renderer`] per [`crate::gpu::GpuContext`], then call the
//! painters in [`figures`] with plain per-entry data and write with [`save_png`].
//! The charts (Fig. 6, the study figure) share their axes, legends and title through
//! [`plot`]. The painters take plain data; [`figures::from_sweep`] alone reads sweep
//! results (and re-plans an entry for Fig. 5 and 6), so this layer sits above `sweep`.

pub mod annotate;
pub mod colormap;
pub mod figures;
pub mod mesh;
pub mod plot;
pub mod renderer;
pub mod smooth;
pub mod text;

pub use figures::save_png;
pub use mesh::Mesh;
pub use renderer::{Camera, Projection, Renderer, Scene, SceneItem, View};
