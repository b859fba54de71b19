//! screwsplit's integration tests: one binary, one module per area.

mod center;
mod cli;
mod collision;
mod contour;
mod cut;
mod document;
mod editor;
mod gui;
mod io;
mod paper;
mod props;
mod slicer;
mod support;
mod thread;
