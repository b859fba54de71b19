//! screwsplit-app: the `screwsplit` program as a library, so tests drive the same code the
//! binary runs. Today: the command line. Next: the desktop editor (its issue).

pub mod cli;
pub mod demo;
