//! screwsplit-core: the document, its commands, and the geometry pipeline of one cut.
//!
//! Everything here is a plain function of data: a [`mesh::Mesh`] in, meshes and reports
//! out. Nothing in this crate knows about windows, GL, egui or OpenXR; the desktop editor,
//! the VR mode and the CLI create [`document::Command`]s and this crate applies them.
//!
//! Units are millimetres (`_mm`) and radians (`_rad`) throughout; geometry is `f64`.
//!
//! Both segmentations are here: our exact cut (`cut`, the default) and the paper's voxel
//! bounding volume and Booleans (`paper`), with the screwing collision check
//! (`collision`: our revolve check and the paper's swept volume), section optimization
//! (`optimize`) and the stage benchmark against the paper's Table 1 (`bench`).
//!
//! Front ends reach the document through [`host`]: one `Session` on a worker thread,
//! commands in, immutable snapshots out.

pub mod arrange;
pub mod bench;
pub mod boolean;
pub mod center;
pub mod collision;
pub mod connector;
pub mod construct;
pub mod contour;
pub mod coupon;
pub mod cut;
pub mod demo;
pub mod document;
pub mod error;
pub mod export;
pub mod geom;
pub mod host;
pub mod ids;
pub mod limits;
pub mod mesh;
pub mod open;
pub mod optimize;
pub mod paper;
pub mod picture;
pub mod pipeline;
pub mod place;
pub mod plan;
pub mod preview;
pub mod progress;
pub mod repair;
pub mod sdf;
pub mod thread;
pub mod tolerance;
pub mod tree;
pub mod wall;

pub use error::{Error, Result};
pub use mesh::Mesh;
