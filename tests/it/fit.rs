//! Split to fit (`core::plan`, `screwsplit fit`): every planned part fits the printer in its
//! print orientation, every cut carries a connector and screws out freely, the plan is one
//! undo step of ordinary cuts, and a saved plan reopens to the same parts, byte for byte.

use glam::DVec3;
use serde_json::Value;

use screwsplit_core::collision::CollisionMethod;
use screwsplit_core::connector::ConnectorKind;
use screwsplit_core::contour::Section;
use screwsplit_core::document::{Command, Evaluator, MergeKey, Project, Session};
use screwsplit_core::export;
use screwsplit_core::pipeline::CutParams;
use screwsplit_core::plan::{self, FitSettings, Plan};
use screwsplit_core::progress::Progress;
use screwsplit_core::tree::PartKind;

use crate::support::*;

fn template() -> CutParams {
    CutParams::new(Section::new(DVec3::ZERO, DVec3::Z, 1.0).expect("section"))
}

/// A session on `name` at `size_mm`, the plan for `build`, and the session with the plan
/// applied as one undo step.
fn planned(name: &str, size_mm: f64, build: [f64; 3]) -> (Session, Plan, FitSettings) {
    let repair = CLOSED_MODELS.iter().any(|c| c.0 == name && c.1);
    let (mut m, mut src) = load_300(name, repair);
    // About the origin, as the load's scaling is.
    m.scale(size_mm / 300.0);
    src.scale *= size_mm / 300.0;
    let mut session = Session::new(Project::new(src), m, Evaluator::default()).expect("session");
    let mut s = FitSettings::new(&session.project().printer, template());
    s.build_volume_mm = build;
    let plan = plan::plan(session.project(), session.source(), &s, &Progress::new()).expect("plan");
    let mut printer = session.project().printer;
    printer.build_volume_mm = build;
    let key = MergeKey::fresh();
    session
        .apply_merging(Command::SetPrinter(printer), Some(key))
        .expect("printer");
    for c in &plan.cuts {
        session
            .apply_merging(
                Command::AddCut {
                    params: c.params,
                    target: Some(c.target),
                },
                Some(key),
            )
            .expect("planned cut");
    }
    (session, plan, s)
}

/// Checks the plan's parts independently of the planner: each in its print orientation
/// (the export's rule) inside the build volume less the margin, closed and solid; every
/// cut with a connector, a collision-free screwing check, and its two pieces' volumes
/// adding up to its part's.
fn check_plan(what: &str, session: &Session, plan: &Plan, s: &FitSettings) {
    let tree = session.tree();
    assert!(plan.complete, "{what}: incomplete: {:?}", plan.unmet);
    let leaves = tree.leaves();
    assert_eq!(leaves.len(), plan.parts, "{what}");
    let [w, d, h] = s.build_volume_mm;
    let m = s.margin_mm;
    for p in &leaves {
        let (oriented, _) = export::print_orientation_for(p, s.build_volume_mm);
        let b = oriented.bbox();
        let size = b.size();
        let flat = (size.x + 2.0 * m <= w && size.y + 2.0 * m <= d)
            || (size.y + 2.0 * m <= w && size.x + 2.0 * m <= d);
        assert!(
            flat && size.z + m <= h && b.min.z.abs() < 1e-6,
            "{what}: part {} is {:.1} × {:.1} × {:.1} mm in print orientation",
            p.id,
            size.x,
            size.y,
            size.z
        );
        if p.kind == PartKind::Piece {
            assert_solid(&p.mesh, &format!("{what}: part {}", p.id));
        }
    }
    let (mut threads, mut dowels) = (0, 0);
    for (id, out) in &tree.cuts {
        let info = &out.info;
        match info.connector.kind {
            ConnectorKind::Dowel => dowels += 1,
            _ => threads += 1,
        }
        let c = info
            .collision
            .as_ref()
            .unwrap_or_else(|| panic!("{what}: cut {id} has no screwing check"));
        assert_eq!(c.method, CollisionMethod::Revolve);
        assert!(!c.collides, "{what}: cut {id} collides: {c}");
        let cut = session
            .project()
            .cuts
            .iter()
            .find(|c| c.id == *id)
            .expect("cut");
        let parent = &tree.parts[&cut.target];
        let [v1, v2] = info.volume_split_mm3;
        let v = parent.mesh.signed_volume();
        assert!(
            rel(v1 + v2, v) < 1e-9,
            "{what}: cut {id}: {v1} + {v2} ≠ {v}"
        );
    }
    assert_eq!((threads, dowels), (plan.threads, plan.dowels), "{what}");
    assert!(plan.parts >= plan.lower_bound, "{what}");
}

#[test]
fn the_demo_bear_at_300_mm_fits_220_by_220_by_250_in_at_most_the_readmes_six_parts() {
    let (mut session, plan, s) = planned("bear", 300.0, [220.0, 220.0, 250.0]);
    check_plan("bear 300 mm", &session, &plan, &s);
    assert!(plan.parts <= 6, "{} parts", plan.parts);
    assert!(plan.parts >= 2, "the 300 mm bear cannot fit whole");
    // Threads wherever they fit: the bear's necks take threads.
    assert_eq!(plan.dowels, 0, "{plan:?}");
    // One undo step: the printer and every cut go back together.
    assert_eq!(session.history().undo_labels().len(), 1);
    assert!(session.undo().expect("undo"));
    assert!(session.project().cuts.is_empty());
    assert_eq!(
        session.project().printer.build_volume_mm,
        [220.0, 220.0, 250.0]
    );
    assert!(session.redo().expect("redo"));
    assert_eq!(session.project().cuts.len(), plan.cuts.len());
    // Every planned cut is an ordinary cut: editable like a hand-placed one.
    let first = session.project().cuts[0].clone();
    let mut moved = first.params;
    moved.section.center_mm += moved.section.normal * 2.0;
    session
        .apply(Command::EditCut {
            id: first.id,
            params: moved,
        })
        .expect("edit a planned cut");
}

/// Saves `session`'s project, reopens it from the file and checks that every part comes
/// back byte for byte.
fn assert_reopens_identical(what: &str, session: &Session) {
    let dir = crate::support::Scratch::dir(&format!("fit-{what}"));
    let file = dir.join("plan.screwsplit");
    session.project().save(&file).expect("save");
    let reopened = screwsplit_core::open::open_project_file(&file).expect("reopen");
    let hashes = |s: &Session| -> Vec<(String, [u8; 32])> {
        s.tree()
            .leaves()
            .iter()
            .map(|p| (p.id.to_string(), p.mesh.content_hash()))
            .collect()
    };
    assert_eq!(hashes(session), hashes(&reopened), "{what}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_saved_plan_reopens_to_byte_identical_parts() {
    let (session, plan, _) = planned("dino_cgal_7828t.stl", 300.0, [180.0, 180.0, 180.0]);
    assert!(plan.complete && plan.parts >= 2, "{plan:?}");
    assert_reopens_identical("dino at 300 mm", &session);
}

/// The acceptance matrix: every closed test model at 300 mm and 600 mm, into two printers.
/// At 600 mm the plans have 6–37 parts.
fn matrix(sizes: &[f64]) {
    for &(name, _) in CLOSED_MODELS {
        for &size in sizes {
            for build in [[220.0, 220.0, 250.0], [180.0, 180.0, 180.0]] {
                let what = format!("{name} at {size} mm into {build:?}");
                let (session, plan, s) = planned(name, size, build);
                check_plan(&what, &session, &plan, &s);
                assert_reopens_identical(&what, &session);
                eprintln!(
                    "{what}: {} parts (lower bound {}), {} threads, {} dowels",
                    plan.parts, plan.lower_bound, plan.threads, plan.dowels
                );
            }
        }
    }
}

#[test]
fn every_closed_model_at_300_mm_splits_to_fit_both_printers() {
    matrix(&[300.0]);
}

/// Six minutes in a debug build on 2 cores (draft connectors in the search made it
/// affordable; it was 20 minutes of release-build CLI runs, four of them incomplete).
#[test]
fn every_closed_model_at_600_mm_splits_to_fit_both_printers() {
    matrix(&[600.0]);
}

/// The bench's target: the planner needs no more parts than the Chopper-style planes-only
/// search. The 300 mm bear into 180³ is the case where the necks alone led the beam to 5
/// parts and planes alone found 4; the planner runs both and keeps the better plan.
#[test]
fn the_planner_needs_no_more_parts_than_the_planes_only_search() {
    let (mut session, ours, s) = planned("bear", 300.0, [180.0, 180.0, 180.0]);
    check_plan("bear 300 mm into 180³", &session, &ours, &s);
    // Plan the model again, from before the plan.
    assert!(session.undo().expect("undo"));
    let planes = FitSettings { necks: false, ..s };
    let baseline = plan::plan(
        session.project(),
        session.source(),
        &planes,
        &Progress::new(),
    )
    .expect("plan");
    assert!(baseline.complete, "{baseline:?}");
    assert_eq!(baseline.found_by, plan::Search::PlanesOnly);
    assert!(
        ours.parts <= baseline.parts,
        "ours {} parts, planes only {}",
        ours.parts,
        baseline.parts
    );
    // Where the planes-only search won (strictly: a tie goes to the necks), the plan is
    // exactly its plan.
    if ours.found_by == plan::Search::PlanesOnly {
        assert_eq!(ours.cuts, baseline.cuts);
    }
}

#[test]
fn a_build_volume_too_small_for_any_thread_is_refused_or_reported() {
    // 10 mm cubes of printer: no settings error, but no plan either; the planner says
    // which part and why and returns its best partial plan.
    let m = demo_300();
    let (_, src) = load_300("bear", false);
    let session = Session::new(Project::new(src), m, Evaluator::default()).expect("session");
    let mut s = FitSettings::new(&session.project().printer, template());
    s.build_volume_mm = [20.0, 20.0, 20.0];
    s.max_parts = Some(3);
    let p = plan::plan(session.project(), session.source(), &s, &Progress::new()).expect("plan");
    assert!(!p.complete);
    assert!(p.cuts.len() <= 2);
    assert!(!p.unmet.is_empty());
    assert!(p.unmet[0].contains("does not fit"), "{:?}", p.unmet);
    let once: std::collections::HashSet<&String> = p.unmet.iter().collect();
    assert_eq!(
        once.len(),
        p.unmet.len(),
        "each unmet part is said once: {:?}",
        p.unmet
    );
    // Out-of-range settings are refused with the parameter named.
    s.margin_mm = 50.0;
    let e = plan::plan(session.project(), session.source(), &s, &Progress::new())
        .unwrap_err()
        .to_string();
    assert!(e.contains("fit margin"), "{e}");
}

#[test]
fn screwsplit_fit_exports_a_plan_whose_parts_all_fit() {
    let out = crate::support::Scratch::new("fit-cli");
    let args: Vec<String> = [
        "screwsplit",
        "fit",
        "@demo",
        "--printer",
        "220x220x250",
        "--out",
        out.to_str().expect("path"),
        "--json",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let (mut o, mut e) = (Vec::new(), Vec::new());
    let code = screwsplit_app::cli::run(&args, &mut o, &mut e);
    let err = String::from_utf8_lossy(&e);
    assert_eq!(code, 0, "{err}");
    let j: Value = serde_json::from_slice(&o).expect("json");
    assert_eq!(j["plan"]["complete"], true, "{j}");
    let parts = j["parts"].as_array().expect("parts");
    assert_eq!(parts.len() as u64, j["plan"]["parts"].as_u64().expect("n"));
    assert!(parts.len() <= 6);
    for p in parts {
        assert_eq!(p["fits"], true, "{p}");
        assert_eq!(p["closed"], true, "{p}");
        assert!(out.join(p["file"].as_str().expect("file")).exists());
    }
    for c in j["cuts"].as_array().expect("cuts") {
        assert_eq!(c["collision"]["collides"], false, "{c}");
    }
    // A printer written wrong is refused with the syntax shown.
    let bad: Vec<String> = [
        "screwsplit",
        "fit",
        "@demo",
        "--printer",
        "220x220",
        "--out",
        "/tmp/x",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let (mut o, mut e) = (Vec::new(), Vec::new());
    assert_eq!(screwsplit_app::cli::run(&bad, &mut o, &mut e), 1);
    let err = String::from_utf8_lossy(&e);
    assert!(err.contains("WIDTHxDEPTHxHEIGHT"), "{err}");
    let _ = std::fs::remove_dir_all(&out);
}
