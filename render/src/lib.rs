//! screwsplit-render: the one renderer of every front end.
//!
//! A front end builds a [`Scene`] of plain data (meshes keyed by content, polylines,
//! markers, discs) and a [`View`] (any view and projection matrix, an asymmetric frustum
//! included), and hands both to the [`Renderer`] that belongs to the GL context it draws
//! into: eframe's glow context inside the desktop's paint callback, a headset's own
//! context on the VR thread, or a [`headless::HeadlessGl`] context for pictures and tests.
//!
//! Architecture invariant: this crate knows nothing of egui, windows or OpenXR; it
//! depends on `core` (for meshes) and three-d, and `app` and `vr` both depend on it.

pub mod framebuffer;
pub mod headless;
pub mod mesh;
pub mod picture;
pub mod renderer;
pub mod scene;
pub mod style;

pub use mesh::{RenderMesh, RenderMeshes};
pub use renderer::{FrameSetup, Renderer};
pub use scene::{Disc, Image, Marker, MeshItem, Polyline, Rgba, Scene, View};
