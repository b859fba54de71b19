//! screwsplit-core: the document, its commands, and the geometry pipeline of one cut.
//!
//! Everything here is a plain function of data: a [`mesh::Mesh`] in, meshes and reports
//! out. Nothing in this crate knows about windows, GL, egui or OpenXR; the desktop editor,
//! the VR mode and the CLI create [`document::Command`]s and this crate applies them.
//!
//! Units are millimetres (`_mm`) and radians (`_rad`) throughout; geometry is `f64`.
//!
//! Not supported yet (each has its issue): the paper's voxel/Boolean segmentation
//! (`SegmentationMethod::Paper` is reserved in the project file), the screwing collision
//! check, and section optimization.

pub mod bench;
pub mod boolean;
pub mod center;
pub mod collision;
pub mod connector;
pub mod contour;
pub mod cut;
pub mod document;
pub mod error;
pub mod export;
pub mod geom;
pub mod mesh;
pub mod optimize;
pub mod paper;
pub mod pipeline;
pub mod place;
pub mod progress;
pub mod sdf;
pub mod thread;
pub mod tolerance;

pub use error::{Error, Result};
pub use mesh::Mesh;
