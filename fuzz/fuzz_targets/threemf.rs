//! Fuzzes the ThreeMf reader: `load_bytes` must return an error or a well-formed mesh, never panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use screwsplit_core::mesh::io::{load_bytes, Format};

fuzz_target!(|data: &[u8]| {
    if let Ok(mesh) = load_bytes(
        data,
        Some(Format::ThreeMf),
        std::path::Path::new("fuzz.3mf"),
    ) {
        let n = mesh.positions.len();
        for (i, p) in mesh.positions.iter().enumerate() {
            assert!(p.is_finite(), "vertex {i} is not finite: {p:?}");
        }
        for (t, tri) in mesh.triangles.iter().enumerate() {
            assert!(
                tri.iter().all(|&i| (i as usize) < n),
                "triangle {t} {tri:?} indexes past {n} vertices"
            );
        }
    }
});
