//! screwsplit's integration tests: one binary, one module per area.

mod center;
mod cli;
mod collision;
mod construct;
mod contour;
mod cut;
mod document;
mod editor;
mod files;
mod fit;
mod fuzz_corpus;
mod gui;
mod host;
mod hostile;
mod io;
mod paper;
mod place;
mod props;
mod render;
mod repair;
mod slicer;
mod support;
mod thread;
mod vr;
mod vr_session;
