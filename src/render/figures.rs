//! Figure painters (placeholder).
pub fn save_png() {}
