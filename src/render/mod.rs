//! Offscreen rendering and the paper's figures (D11): surface meshes from masks,
//! a wgpu mesh renderer, colour maps, text and annotation, and the figure painters.

pub mod annotate;
pub mod colormap;
pub mod figures;
pub mod mesh;
pub mod renderer;
pub mod text;

pub use figures::save_png;
pub use mesh::Mesh;
pub use renderer::{Camera, Projection, Renderer, Scene, SceneItem, View};
