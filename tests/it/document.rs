//! The document: commands, undo/redo, editing an earlier cut, drags as one step, project
//! files, and byte-identical recomputation.

use glam::DVec3;
use screwsplit_core::contour::Section;
use screwsplit_core::document::{self, Command, Evaluator, Project, Scaling, Session};
use screwsplit_core::export;
use screwsplit_core::pipeline::CutParams;

use crate::support::*;

const ARM: (DVec3, DVec3) = (DVec3::new(85.0, 45.0, 5.0), DVec3::X);
const HEAD: (DVec3, DVec3) = (DVec3::new(0.0, 75.0, 0.0), DVec3::Y);

fn params(s: (DVec3, DVec3), r: f64) -> CutParams {
    CutParams {
        section: Section::new(s.0, s.1, r).unwrap(),
        center_method: Default::default(),
        method: Default::default(),
        connector: Default::default(),
    }
}

fn demo_session() -> Session {
    let (m, src) = document::load_source(&demo_path(), Scaling::MaxExtent(300.0)).unwrap();
    Session::new(Project::new(src), m, Evaluator::default()).unwrap()
}

/// All export files as bytes.
fn files(s: &Session) -> Vec<(String, Vec<u8>)> {
    export::render(s.project(), s.tree()).unwrap().0
}

#[test]
fn undo_redo_and_editing_an_earlier_cut_restore_identical_parts() {
    let mut s = demo_session();
    assert_eq!(s.tree().leaves().len(), 1);
    s.apply(Command::AddCut {
        params: params(ARM, 20.0),
        target: None,
    })
    .unwrap();
    assert_eq!(s.tree().leaves().len(), 2);
    s.apply(Command::AddCut {
        params: params(HEAD, 60.0),
        target: None,
    })
    .unwrap();
    assert_eq!(s.tree().leaves().len(), 3);
    // The head cut went to the remainder of the arm cut.
    assert_eq!(s.project().cuts[1].target, "1b");
    let two_cuts = files(&s);

    assert!(s.undo().unwrap());
    assert_eq!(s.tree().leaves().len(), 2);
    assert!(s.redo().unwrap());
    assert_eq!(files(&s), two_cuts, "redo gives byte-identical parts");

    // Edit the first cut's bolt ratio: parts change, downstream recomputes; edit back: same.
    let mut p = s.project().cuts[0].params;
    let orig = p;
    p.connector.bolt_ratio = 0.45;
    s.apply(Command::EditCut { id: 1, params: p }).unwrap();
    let edited = files(&s);
    assert_ne!(edited, two_cuts);
    assert_eq!(s.tree().leaves().len(), 3);
    s.apply(Command::EditCut {
        id: 1,
        params: orig,
    })
    .unwrap();
    assert_eq!(files(&s), two_cuts);
    s.undo().unwrap();
    assert_eq!(files(&s), edited);
    s.undo().unwrap();
    assert_eq!(files(&s), two_cuts);
    assert_eq!(s.history().undo_labels(), vec!["Add cut", "Add cut"]);
}

#[test]
fn a_project_file_saved_and_reopened_recomputes_identical_parts() {
    let mut s = demo_session();
    s.apply(Command::AddCut {
        params: params(ARM, 20.0),
        target: None,
    })
    .unwrap();
    s.apply(Command::RenamePart {
        part: "1a".into(),
        name: "Right Arm".into(),
    })
    .unwrap();
    let before = files(&s);
    assert!(before.iter().any(|(f, _)| f == "01-right-arm.stl"));
    let dir = std::env::temp_dir().join(format!("ss-doc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("bear.screwsplit");
    s.project().save(&f).unwrap();
    let p = Project::load(&f).unwrap();
    assert_eq!(&p, s.project());
    let (m, _) = document::load_source(&demo_path(), Scaling::Factor(p.source.scale)).unwrap();
    let s2 = Session::new(p, m, Evaluator::default()).unwrap();
    assert_eq!(files(&s2), before);
    // A newer format version is refused with the fix named.
    let newer = s
        .project()
        .to_json()
        .replace("\"version\": 1", "\"version\": 99");
    let e = Project::from_json(&newer).unwrap_err().to_string();
    assert!(e.contains("update screwsplit"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_drag_is_one_undo_step_and_a_failing_command_changes_nothing() {
    let mut s = demo_session();
    s.apply(Command::AddCut {
        params: params(ARM, 20.0),
        target: None,
    })
    .unwrap();
    let n_steps = s.history().undo_labels().len();
    for i in 0..5 {
        let mut p = params(ARM, 20.0);
        p.section.center_mm.x = 85.0 + i as f64;
        s.apply_merging(Command::EditCut { id: 1, params: p }, Some(7))
            .unwrap();
    }
    assert_eq!(
        s.history().undo_labels().len(),
        n_steps + 1,
        "five drag events, one step"
    );
    assert_eq!(s.project().cuts[0].params.section.center_mm.x, 89.0);
    s.undo().unwrap();
    assert_eq!(s.project().cuts[0].params.section.center_mm.x, 85.0);

    let before = s.project().clone();
    let miss = params((DVec3::new(500.0, 0.0, 0.0), DVec3::X), 5.0);
    let e = s
        .apply(Command::AddCut {
            params: miss,
            target: None,
        })
        .unwrap_err()
        .to_string();
    assert!(e.contains("misses") || e.contains("does not cross"), "{e}");
    assert_eq!(s.project(), &before);
    let e = s
        .apply(Command::EditCut {
            id: 1,
            params: miss,
        })
        .unwrap_err()
        .to_string();
    assert!(!e.is_empty());
    assert_eq!(s.project(), &before);
}

#[test]
fn removing_a_cut_removes_the_cuts_on_its_parts_and_the_cache_is_used() {
    let mut s = demo_session();
    s.apply(Command::AddCut {
        params: params(ARM, 20.0),
        target: None,
    })
    .unwrap();
    s.apply(Command::AddCut {
        params: params(HEAD, 60.0),
        target: None,
    })
    .unwrap();
    let cached = s.evaluator().cached();
    assert_eq!(cached, 2);
    s.apply(Command::RemoveCut { id: 1 }).unwrap();
    assert!(s.project().cuts.is_empty());
    s.undo().unwrap();
    assert_eq!(s.project().cuts.len(), 2);
    assert_eq!(
        s.evaluator().cached(),
        2,
        "undo reuses the cached cut results"
    );
}
