//! The document: commands, undo/redo, editing an earlier cut, drags as one step, project
//! files, and byte-identical recomputation.

use glam::DVec3;
use screwsplit_core::contour::Section;
use screwsplit_core::document::{
    self, Command, CutId, Evaluator, MergeKey, PartId, Project, Scaling, Session,
};
use screwsplit_core::export;
use screwsplit_core::pipeline::CutParams;

use crate::support::*;

const ARM: (DVec3, DVec3) = (DVec3::new(85.0, 45.0, 5.0), DVec3::X);
const HEAD: (DVec3, DVec3) = (DVec3::new(0.0, 75.0, 0.0), DVec3::Y);

fn params(s: (DVec3, DVec3), r: f64) -> CutParams {
    CutParams::new(Section::new(s.0, s.1, r).unwrap())
}

fn demo_session() -> Session {
    let (m, src) = document::load_source(&demo_path(), Scaling::MaxExtent(300.0)).unwrap();
    Session::new(Project::new(src), m, Evaluator::default()).unwrap()
}

/// All export files as bytes.
fn files(s: &Session) -> Vec<(String, Vec<u8>)> {
    export::render(s.project(), s.tree(), None).unwrap().files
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
    assert_eq!(s.project().cuts[1].target.to_string(), "1b");
    let two_cuts = files(&s);

    assert!(s.undo().unwrap());
    assert_eq!(s.tree().leaves().len(), 2);
    assert!(s.redo().unwrap());
    assert_eq!(files(&s), two_cuts, "redo gives byte-identical parts");

    // Edit the first cut's clearance: parts change, downstream recomputes; edit back: same.
    let mut p = s.project().cuts[0].params;
    let orig = p;
    p.connector.clearance_mm = 0.45;
    s.apply(Command::EditCut {
        id: CutId(1),
        params: p,
    })
    .unwrap();
    let edited = files(&s);
    assert_ne!(edited, two_cuts);
    assert_eq!(s.tree().leaves().len(), 3);
    s.apply(Command::EditCut {
        id: CutId(1),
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
        part: "1a".parse::<PartId>().unwrap(),
        name: "Right Arm".into(),
    })
    .unwrap();
    let before = files(&s);
    assert!(before.iter().any(|(f, _)| f == "01-right-arm.stl"));
    let dir = crate::support::Scratch::dir("doc");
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
        .unwrap()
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
        s.apply_merging(
            Command::EditCut {
                id: CutId(1),
                params: p,
            },
            Some(MergeKey(7)),
        )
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
            id: CutId(1),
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
    s.apply(Command::RemoveCut { id: CutId(1) }).unwrap();
    assert!(s.project().cuts.is_empty());
    s.undo().unwrap();
    assert_eq!(s.project().cuts.len(), 2);
    assert_eq!(
        s.evaluator().cached(),
        2,
        "undo reuses the cached cut results"
    );
}

#[test]
fn a_cancelled_evaluation_leaves_the_session_as_it_was() {
    use screwsplit_core::progress::Progress;
    use std::sync::Arc;
    let mut s = demo_session();
    let p = Arc::new(Progress::new());
    s.set_progress(p.clone());
    p.cancel();
    let before = s.project().to_json().unwrap();
    let e = s
        .apply(Command::AddCut {
            params: params(ARM, 20.0),
            target: None,
        })
        .unwrap_err();
    assert!(matches!(e, screwsplit_core::Error::Cancelled), "{e}");
    assert_eq!(s.project().to_json().unwrap(), before);
    assert_eq!(s.tree().leaves().len(), 1);
    assert!(s.history().undo_labels().is_empty());
    // With a fresh progress the same command goes through and reports every stage.
    let p = Arc::new(Progress::new());
    s.set_progress(p.clone());
    s.apply(Command::AddCut {
        params: params(ARM, 20.0),
        target: None,
    })
    .unwrap();
    assert_eq!(p.fraction(), 1.0);
    assert_eq!(s.tree().leaves().len(), 2);
}

#[test]
fn the_preview_agrees_with_the_cut() {
    use screwsplit_core::pipeline::{preview_cut, run_cut};
    use screwsplit_core::tolerance::Tolerances;
    let m = demo_300();
    let tol = Tolerances::default();
    let p = params(ARM, 20.0);
    let pv = preview_cut(&m, &p, &tol).unwrap();
    let out = run_cut(
        &m,
        &p,
        &tol,
        &screwsplit_core::boolean::ManifoldEngine::default(),
    )
    .unwrap();
    assert!((pv.center_mm - out.info.center_mm).length() < 1e-9);
    assert!(rel(pv.volumes_mm3[0], out.split[0].signed_volume()) < 1e-12);
    assert!(rel(pv.volumes_mm3[1], out.split[1].signed_volume()) < 1e-12);
    assert!(rel(pv.face_area_mm2, out.info.face_area_mm2) < 1e-12);
    // The preview shows the connector the cut makes, after the wall proof (on the arm it
    // steps the M24 the sizing rule gives down to M16).
    let built = &out.info.connector;
    assert_eq!(pv.connector.kind, built.kind);
    assert_eq!(pv.connector.diameter_mm, built.nominal_diameter_mm);
    assert_eq!(pv.connector.pitch_mm, built.pitch_mm);
    assert_eq!(pv.connector.length_mm, built.length_mm);
    assert!(built.nominal_diameter_mm < 24.0, "{built:?}");
    // A section away from the model says so.
    let far = params((DVec3::new(0.0, 1000.0, 0.0), DVec3::Y), 10.0);
    let e = preview_cut(&m, &far, &tol).unwrap_err().to_string();
    assert!(e.contains("does not cross the model"), "{e}");
}

#[test]
fn a_click_on_a_cylinder_places_a_section_across_its_axis() {
    use screwsplit_core::mesh::bvh::Bvh;
    use screwsplit_core::place::thinnest_section;
    use screwsplit_core::tolerance::Tolerances;
    // A 20 mm-radius rod, 200 mm long along z, on a wide base slab so that the rod is the
    // limb; click its side from +x.
    let rod = cylinder(20.0, 0.0, 200.0, 96);
    let slab = grid_box(
        DVec3::new(-80.0, -80.0, -40.0),
        DVec3::new(80.0, 80.0, 0.5),
        2,
    );
    let m = boolean(&rod, &slab, screwsplit_core::boolean::BoolOp::Union);
    let bvh = Bvh::build(&m);
    let origin = DVec3::new(300.0, 0.5, 120.0);
    let hit = bvh.ray_cast(&m, origin, -DVec3::X, 0.0).unwrap();
    let pl = thinnest_section(&m, &bvh, hit.point, -DVec3::X, &Tolerances::default()).unwrap();
    let n = pl.section.normal;
    assert!(
        n.z > 0.99,
        "normal {n:?} is not the rod's axis (pointing away from the base)"
    );
    assert!((pl.section.center_mm.x).abs() < 0.5 && (pl.section.center_mm.z - 120.0).abs() < 1e-6);
    // The area is the rod's cross-section (a 96-gon of radius 20).
    let a = 0.5 * 96.0 * 400.0 * (std::f64::consts::TAU / 96.0).sin();
    assert!(rel(pl.area_mm2, a) < 1e-3, "area {} vs {a}", pl.area_mm2);
}

#[test]
fn the_cut_cache_is_bounded_by_bytes_and_keeps_what_the_tree_uses() {
    // A budget of one byte: only the latest evaluation's results stay.
    let (m, src) = document::load_source(&demo_path(), Scaling::MaxExtent(300.0)).unwrap();
    let mut s = Session::new(
        Project::new(src),
        m,
        Evaluator::default().with_cache_budget(1),
    )
    .unwrap();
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
    assert_eq!(s.evaluator().cached(), 2, "both cuts of the tree stay");
    let two_cuts = files(&s);
    let mut p = s.project().cuts[0].params;
    p.connector.clearance_mm = 0.45;
    s.apply(Command::EditCut {
        id: CutId(1),
        params: p,
    })
    .unwrap();
    // The edit made two new results (the head's input changed too); the old two went.
    assert_eq!(s.evaluator().cached(), 2);
    let bytes = s.evaluator().cached_bytes();
    assert!(bytes > 1_000_000, "{bytes} bytes for two cuts of the bear");
    // Undo recomputes what was evicted, byte for byte.
    s.undo().unwrap();
    assert_eq!(files(&s), two_cuts);
    // With the default budget the same steps keep all four.
    let mut s = demo_session();
    for c in [ARM, HEAD] {
        let r = if c == ARM { 20.0 } else { 60.0 };
        s.apply(Command::AddCut {
            params: params(c, r),
            target: None,
        })
        .unwrap();
    }
    s.apply(Command::EditCut {
        id: CutId(1),
        params: p,
    })
    .unwrap();
    assert_eq!(s.evaluator().cached(), 4);
    assert!(s.evaluator().cached_bytes() <= screwsplit_core::document::DEFAULT_CACHE_BYTES);
}

#[test]
fn the_subdivided_demo_opens_and_its_project_reopens_at_the_same_size() {
    use screwsplit_core::open;
    let s = open::open_model("@demo:1", None, Default::default()).unwrap();
    let n = s.source().triangle_count();
    assert_eq!(n, 27_648 * 4);
    assert_eq!(open::model_arg(&s), "@demo:1");
    let again = open::open_project(s.project().clone(), std::path::Path::new(".")).unwrap();
    assert_eq!(again.source().triangle_count(), n);
    assert_eq!(again.source().key(), s.source().key());
    for bad in ["@demo:9", "@demo:x"] {
        let e = open::open_model(bad, None, Default::default())
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("@demo"), "{bad}: {e}");
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 256, ..Default::default() })]

    /// A project's floats come back from its JSON bit for bit (serde_json's
    /// `float_roundtrip`): without it a section could reopen one ulp off, and every part
    /// after it with different bytes.
    #[test]
    fn a_projects_floats_survive_its_json_bit_for_bit(
        c in proptest::array::uniform3(-1e4f64..1e4),
        n in proptest::array::uniform3(-1.0f64..1.0),
        r in 1e-3f64..1e3,
        clearance in 0.0f64..2.0,
    ) {
        let n = DVec3::from_array(n);
        proptest::prop_assume!(n.length() > 1e-3);
        let (_, src) = load_300("bear", false);
        let mut project = Project::new(src);
        let mut params = CutParams::new(Section::new(DVec3::from_array(c), n, r).unwrap());
        params.connector.clearance_mm = clearance;
        project.cuts.push(document::Cut {
            id: CutId(1),
            target: PartId::Root,
            params,
        });
        project.next_cut_id = 2;
        let back = Project::from_json(&project.to_json().unwrap()).unwrap();
        let (a, b) = (&project.cuts[0].params, &back.cuts[0].params);
        for (x, y) in a.section.center_mm.to_array().iter().zip(b.section.center_mm.to_array()) {
            proptest::prop_assert_eq!(x.to_bits(), y.to_bits());
        }
        for (x, y) in a.section.normal.to_array().iter().zip(b.section.normal.to_array()) {
            proptest::prop_assert_eq!(x.to_bits(), y.to_bits());
        }
        proptest::prop_assert_eq!(a.section.radius_mm.to_bits(), b.section.radius_mm.to_bits());
        proptest::prop_assert_eq!(
            a.connector.clearance_mm.to_bits(),
            b.connector.clearance_mm.to_bits()
        );
    }
}
