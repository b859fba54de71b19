//! Replays the committed fuzz corpus (`tests/data/fuzz/<target>/`) through the functions
//! the cargo-fuzz targets call (`fuzz/README.md`): no input may panic, and whatever parses
//! must be well formed (finite vertices, indices in range; a finite non-zero normal).

use std::cell::Cell;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;
use std::sync::Once;

use screwsplit_core::contour::Section;
use screwsplit_core::document::Project;
use screwsplit_core::mesh::io::{load_bytes, Format};

use crate::support::data;

thread_local! {
    /// Set by the panic hook on the thread that panicked, caught or not.
    static PANICKED: Cell<bool> = const { Cell::new(false) };
}

/// Chains a panic hook that marks the panicking thread, so that a panic the reader itself
/// catches (the `catch_unwind` around tobj) still fails the replay, as it fails the fuzzer
/// (libFuzzer aborts on any panic). Other tests' panics only mark their own threads.
fn watch_panics() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            PANICKED.with(|p| p.set(true));
            previous(info);
        }));
    });
}

/// Runs `check` on every file of `tests/data/fuzz/<target>/`, each under `catch_unwind`,
/// and fails naming every file that panicked, with its message (or "a panic caught
/// inside" when the code under test caught it).
fn replay(target: &str, check: impl Fn(&[u8])) {
    watch_panics();
    let dir = data(&format!("fuzz/{target}"));
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("directory entry").path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "{}: no corpus files", dir.display());
    let mut failed = Vec::new();
    for f in &files {
        let bytes = std::fs::read(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        PANICKED.with(|p| p.set(false));
        let result = catch_unwind(AssertUnwindSafe(|| check(&bytes)));
        if result.is_ok() && PANICKED.with(|p| p.get()) {
            let name = f.file_name().unwrap_or_default().to_string_lossy();
            failed.push(format!("{name}: a panic caught inside"));
        }
        if let Err(payload) = result {
            let msg = payload
                .downcast_ref::<String>()
                .map(String::as_str)
                .or_else(|| payload.downcast_ref::<&str>().copied())
                .unwrap_or("(non-string panic)");
            let name = f.file_name().unwrap_or_default().to_string_lossy();
            failed.push(format!("{name}: {msg}"));
        }
    }
    assert!(
        failed.is_empty(),
        "{target}: {} of {} corpus files panicked:\n  {}",
        failed.len(),
        files.len(),
        failed.join("\n  ")
    );
}

/// What `fuzz/fuzz_targets/{stl,obj,ply,threemf}.rs` do.
fn check_mesh(bytes: &[u8], format: Format, name: &str) {
    if let Ok(mesh) = load_bytes(bytes, Some(format), Path::new(name)) {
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
}

#[test]
fn stl_corpus() {
    replay("stl", |b| check_mesh(b, Format::Stl, "fuzz.stl"));
}

#[test]
fn obj_corpus() {
    replay("obj", |b| check_mesh(b, Format::Obj, "fuzz.obj"));
}

#[test]
fn ply_corpus() {
    replay("ply", |b| check_mesh(b, Format::Ply, "fuzz.ply"));
}

#[test]
fn threemf_corpus() {
    replay("threemf", |b| check_mesh(b, Format::ThreeMf, "fuzz.3mf"));
}

/// What `fuzz/fuzz_targets/project.rs` does.
#[test]
fn project_corpus() {
    replay("project", |b| {
        if let Ok(text) = std::str::from_utf8(b) {
            let _ = Project::from_json(text);
        }
    });
}

/// What `fuzz/fuzz_targets/section.rs` does.
#[test]
fn section_corpus() {
    replay("section", |b| {
        if let Ok(text) = std::str::from_utf8(b) {
            if let Ok(s) = Section::parse(text) {
                assert!(
                    s.normal.is_finite() && s.normal.length() > 0.0,
                    "bad normal {:?} from {text:?}",
                    s.normal
                );
                assert!(
                    s.radius_mm.is_finite() && s.radius_mm > 0.0,
                    "bad radius {} from {text:?}",
                    s.radius_mm
                );
            }
        }
    });
}
