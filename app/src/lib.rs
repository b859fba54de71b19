//! screwsplit-app: the `screwsplit` program as a library, so tests drive the same code the
//! binary runs: the desktop editor ([`editor`]) and the command line ([`cli`]).

pub mod alloc;
pub mod cli;
pub mod editor;
pub mod frame_bench;
