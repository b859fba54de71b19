//! screwsplit-vr: the VR mode (OpenXR). Not built yet — its issue describes it; the crate
//! exists so the workspace has its final shape and the dependency rule (`vr` depends on
//! `core`, never on `app`) is checked from the start.
