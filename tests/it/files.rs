//! Saving never loses a file: a save whose serialization or write fails leaves the previous
//! file byte-identical and no temporary file behind; the editor says so and stays dirty.

use std::io::Write as _;
use std::path::Path;

use screwsplit_core::document::{save_json, write_atomic, write_atomic_with};

fn tmp(name: &str) -> crate::support::Scratch {
    crate::support::Scratch::dir(&format!("files-{name}"))
}

/// The names in `dir`, sorted.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// A value whose serialization fails (as a NaN key or a broken writer would).
struct Unserializable;

impl serde::Serialize for Unserializable {
    fn serialize<S: serde::Serializer>(&self, _: S) -> Result<S::Ok, S::Error> {
        Err(serde::ser::Error::custom("injected serialization failure"))
    }
}

#[test]
fn a_failed_serialization_or_write_leaves_the_previous_file_byte_identical() {
    let dir = tmp("atomic");
    let f = dir.join("p.screwsplit");
    let before = b"{\"version\": 1, \"the\": \"previous project\"}".to_vec();
    std::fs::write(&f, &before).unwrap();

    // Serialization fails: nothing is written at all.
    let e = save_json(&f, &Unserializable).unwrap_err().to_string();
    assert!(
        e.contains("injected serialization failure") && e.contains("not written"),
        "{e}"
    );
    assert_eq!(std::fs::read(&f).unwrap(), before);

    // The write fails half way (a full disk): the old bytes stay, the temp file goes.
    let e = write_atomic_with(&f, |file| {
        file.write_all(b"{\"version\": 1, \"half")?;
        Err(std::io::Error::other("injected: no space left on device"))
    })
    .unwrap_err()
    .to_string();
    assert!(e.contains("no space left"), "{e}");
    assert_eq!(std::fs::read(&f).unwrap(), before);
    assert_eq!(names(&dir), vec!["p.screwsplit"]);

    // A target that cannot be replaced (a folder of that name): refused, folder intact.
    let blocked = dir.join("blocked.screwsplit");
    std::fs::create_dir(&blocked).unwrap();
    std::fs::write(blocked.join("keep.txt"), b"mine").unwrap();
    assert!(write_atomic(&blocked, b"new").is_err());
    assert_eq!(std::fs::read(blocked.join("keep.txt")).unwrap(), b"mine");
    // A folder that does not exist: refused, nothing made.
    assert!(write_atomic(&dir.join("no/such/folder/p.screwsplit"), b"new").is_err());
    assert_eq!(names(&dir), vec!["blocked.screwsplit", "p.screwsplit"]);

    // A temp-looking file of the user's is never touched.
    let theirs = dir.join(".p.screwsplit.tmp");
    std::fs::write(&theirs, b"user data").unwrap();
    write_atomic(&f, b"new bytes").unwrap();
    assert_eq!(std::fs::read(&f).unwrap(), b"new bytes");
    assert_eq!(std::fs::read(&theirs).unwrap(), b"user data");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_editor_reports_a_failed_save_and_keeps_the_old_file() {
    use glam::DVec3;
    use screwsplit_app::editor::state::Editor;
    use screwsplit_core::contour::Section;
    let dir = tmp("editor-save");
    let mut ed = Editor::demo(None).unwrap();
    let good = dir.join("bear.screwsplit");
    assert!(ed.save(Some(good.clone())));
    let saved = std::fs::read(&good).unwrap();
    ed.new_section(Section::new(DVec3::new(85.0, 45.0, 5.0), DVec3::X, 20.0).unwrap());
    assert!(ed.commit_section());
    assert!(ed.settle(std::time::Duration::from_secs(120)));
    assert_eq!(ed.project().cuts.len(), 1);
    assert!(ed.dirty());
    // Save over a folder of that name: refused with a message, nothing lost.
    let blocked = dir.join("blocked.screwsplit");
    std::fs::create_dir(&blocked).unwrap();
    assert!(!ed.save(Some(blocked.clone())));
    let last = ed.messages.last().unwrap();
    assert!(
        last.error && last.text.contains("saving failed"),
        "{last:?}"
    );
    assert!(ed.dirty(), "a failed save leaves the project unsaved");
    assert!(blocked.is_dir());
    assert_eq!(
        std::fs::read(&good).unwrap(),
        saved,
        "the earlier save is untouched"
    );
    // Saving where it can succeeds and the project is clean again.
    assert!(ed.save(None));
    assert!(!ed.dirty());
    assert_ne!(std::fs::read(&good).unwrap(), saved);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_export_replaces_only_a_folder_of_its_own() {
    use screwsplit_core::export::{export_folder, ExportGuard, MARKER};
    let dir = tmp("export");
    let s = screwsplit_core::open::open_model("@demo", None, Default::default()).unwrap();
    let out = dir.join("parts");
    export_folder(s.project(), s.tree(), &out, &ExportGuard::default(), None).unwrap();
    let first = names(&out);
    assert_eq!(
        first,
        vec![
            MARKER,
            "01-demo-bear.stl",
            "ASSEMBLY.md",
            "assembly.3mf",
            "assembly.json",
            "plate-01.3mf"
        ]
    );
    // An earlier export's folder is replaced.
    export_folder(s.project(), s.tree(), &out, &ExportGuard::default(), None).unwrap();
    assert_eq!(names(&out), first);
    // A folder holding anything else — a project file, the user's notes — is refused,
    // and nothing in it is touched.
    std::fs::write(out.join("bear.screwsplit"), b"the user's project").unwrap();
    let e = export_folder(s.project(), s.tree(), &out, &ExportGuard::default(), None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("bear.screwsplit") && e.contains("did not write"),
        "{e}"
    );
    assert_eq!(
        std::fs::read(out.join("bear.screwsplit")).unwrap(),
        b"the user's project"
    );
    let mine = dir.join("mine");
    std::fs::create_dir(&mine).unwrap();
    std::fs::write(mine.join("notes.txt"), b"keep").unwrap();
    assert!(export_folder(s.project(), s.tree(), &mine, &ExportGuard::default(), None).is_err());
    assert_eq!(names(&mine), vec!["notes.txt"]);
    // A folder of files that look like an export's but that no export marked is refused
    // too (screwsplit did not write them).
    let look = dir.join("lookalike");
    std::fs::create_dir(&look).unwrap();
    std::fs::write(look.join("01-demo-bear.stl"), b"someone else's").unwrap();
    assert!(export_folder(s.project(), s.tree(), &look, &ExportGuard::default(), None).is_err());
    assert_eq!(
        std::fs::read(look.join("01-demo-bear.stl")).unwrap(),
        b"someone else's"
    );
    std::fs::remove_dir_all(&look).unwrap();
    // With force, the parts go beside the user's files, which are kept byte for byte.
    let force = ExportGuard {
        force: true,
        ..ExportGuard::default()
    };
    export_folder(s.project(), s.tree(), &mine, &force, None).unwrap();
    assert_eq!(std::fs::read(mine.join("notes.txt")).unwrap(), b"keep");
    assert!(names(&mine).contains(&"01-demo-bear.stl".to_string()));
    // A folder holding a protected file (the model, the project) is refused even so.
    let guard = ExportGuard {
        protect: vec![mine.join("notes.txt")],
        force: true,
    };
    let e = export_folder(s.project(), s.tree(), &mine, &guard, None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("notes.txt") && e.contains("choose another folder"),
        "{e}"
    );
    // No temporary folder is left beside them.
    assert_eq!(names(&dir), vec!["mine", "parts"]);
    let _ = std::fs::remove_dir_all(&dir);
}
