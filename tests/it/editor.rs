//! The desktop editor driven through its real UI with egui_kittest (no GPU): place a
//! section in the inspector, cut, undo, redo, rename, edit a cut's bolt ratio.

use egui::{Key, Modifiers};
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;

use screwsplit_app::editor::state::{Editor, Selection};
use screwsplit_app::editor::EditorApp;
use screwsplit_core::document::{CutId, PartId};

fn pid(s: &str) -> PartId {
    s.parse().expect("a part id")
}

fn harness() -> Harness<'static, EditorApp> {
    let ed = Editor::demo(None).expect("the demo opens");
    Harness::builder()
        .with_size(egui::vec2(1400.0, 900.0))
        .build_ui_state(
            |ui, app: &mut EditorApp| app.ui(ui, false),
            EditorApp::new(ed),
        )
}

/// Steps until neither the host nor the preview worker has work (at most ~60 s), then a
/// few frames more.
fn settle(h: &mut Harness<'static, EditorApp>) {
    let idle = |h: &Harness<'static, EditorApp>| !h.state().ed.busy() && !h.state().ed.previewing();
    for _ in 0..6000 {
        h.step();
        if idle(h) {
            h.step();
            if idle(h) {
                break;
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    assert!(idle(h), "a job did not finish in time");
    h.run_steps(4);
}

/// Places a section through the right arm and cuts it with Enter.
fn cut_right_arm(h: &mut Harness<'static, EditorApp>) {
    h.state_mut().ed.new_section(
        screwsplit_core::contour::Section::new(
            glam::DVec3::new(85.0, 45.0, 5.0),
            glam::DVec3::X,
            30.0,
        )
        .unwrap(),
    );
    h.key_press(Key::Enter);
    h.run_steps(1);
    settle(h);
}

fn type_into(h: &mut Harness<'static, EditorApp>, label: &str, text: &str) {
    h.get_by_label(label).click();
    h.run_steps(2);
    h.key_press_modifiers(Modifiers::COMMAND, Key::A);
    h.run_steps(1);
    h.get_by_label(label).type_text(text);
    h.run_steps(2);
    settle(h);
}

fn leaves(h: &Harness<'static, EditorApp>) -> Vec<String> {
    h.state()
        .ed
        .snap()
        .tree
        .leaves()
        .into_iter()
        .map(|p| p.id.to_string())
        .collect()
}

fn errors(h: &Harness<'static, EditorApp>) -> Vec<String> {
    h.state()
        .ed
        .messages
        .iter()
        .filter(|m| m.error)
        .map(|m| m.text.clone())
        .collect()
}

#[test]
fn cut_undo_redo_rename_and_edit_through_the_ui() {
    let mut h = harness();
    h.run_steps(2);
    assert_eq!(leaves(&h), vec!["root"]);

    // Place a section through the inspector: the right arm.
    h.get_by_label("New section").click();
    h.run_steps(2);
    type_into(&mut h, "Section", "85,45,5,1,0,0,60");
    {
        let e = h
            .state()
            .ed
            .edit
            .as_ref()
            .expect("a section is being edited");
        assert_eq!(e.params.section.center_mm.x, 85.0);
        let pv = e.preview.as_ref().expect("the arm section is valid");
        assert!(pv.volumes_mm3[0] > 0.0 && pv.volumes_mm3[0] < 0.1 * pv.volumes_mm3[1]);
        assert!(pv.connector.diameter_mm >= 5.0);
    }
    // The live preview says what bolt it would make.
    h.get_by_label_contains("Makes: bolt M");

    h.get_by_label("Cut").click();
    h.run_steps(1);
    settle(&mut h);
    assert_eq!(errors(&h), Vec::<String>::new());
    assert_eq!(leaves(&h), vec!["1a", "1b"]);
    h.get_by_label("piece-1");
    h.get_by_label("Cut 1 (splits root)");
    let v_before: f64 = h.state().ed.leaf_summary().iter().map(|p| p.4).sum();
    assert!(v_before > 0.0);

    // Undo: one part again; redo: two.
    h.get_by_label("Undo").click();
    h.run_steps(1);
    settle(&mut h);
    assert_eq!(leaves(&h), vec!["root"]);
    assert!(h.query_by_label("piece-1").is_none());
    h.get_by_label("Redo").click();
    h.run_steps(1);
    settle(&mut h);
    assert_eq!(leaves(&h), vec!["1a", "1b"]);

    // Keyboard undo/redo too.
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.run_steps(1);
    settle(&mut h);
    assert_eq!(leaves(&h), vec!["root"]);
    h.key_press_modifiers(Modifiers::COMMAND, Key::Y);
    h.run_steps(1);
    settle(&mut h);
    assert_eq!(leaves(&h), vec!["1a", "1b"]);

    // Rename the cut-off piece.
    h.get_by_label("piece-1").click();
    h.run_steps(2);
    assert_eq!(h.state().ed.selection, Selection::Part(pid("1a")));
    type_into(&mut h, "Name", "right-arm");
    h.get_by_label("Rename").click();
    h.run_steps(1);
    settle(&mut h);
    assert_eq!(h.state().ed.snap().tree.parts[&pid("1a")].name, "right-arm");
    h.get_by_label("right-arm");

    // Edit the cut's bolt ratio: the parts are recomputed with a smaller bolt.
    let d0 = h.state().ed.snap().tree.cuts[0]
        .1
        .info
        .connector
        .nominal_diameter_mm;
    let hash0 = h.state().ed.snap().tree.parts[&pid("1a")]
        .mesh
        .content_hash();
    h.get_by_label("Cut 1 (splits root)").click();
    h.run_steps(2);
    assert_eq!(h.state().ed.selection, Selection::Cut(CutId(1)));
    h.get_by_label("Bolt ratio").click();
    h.run_steps(2);
    h.key_press_modifiers(Modifiers::COMMAND, Key::A);
    h.run_steps(1);
    h.get_by_label("Bolt ratio").type_text("0.4");
    h.key_press(Key::Enter);
    h.run_steps(3);
    settle(&mut h);
    assert_eq!(errors(&h), Vec::<String>::new());
    let cut = &h.state().ed.project().cuts[0];
    assert!((cut.params.connector.bolt_ratio - 0.4).abs() < 1e-9);
    let d1 = h.state().ed.snap().tree.cuts[0]
        .1
        .info
        .connector
        .nominal_diameter_mm;
    assert!(d1 < d0, "bolt M{d1} is not smaller than M{d0}");
    assert_ne!(
        h.state().ed.snap().tree.parts[&pid("1a")]
            .mesh
            .content_hash(),
        hash0
    );
    // The rename survives the recompute; one undo step took the edit.
    assert_eq!(h.state().ed.snap().tree.parts[&pid("1a")].name, "right-arm");
    assert_eq!(
        h.state().ed.snap().undo.last().map(String::as_str),
        Some("Edit cut 1")
    );
    // Volume is conserved by the split whatever the bolt (bolt and hole cancel up to the
    // thread clearance).
    let v_after: f64 = h.state().ed.leaf_summary().iter().map(|p| p.4).sum();
    assert!((v_after - v_before).abs() < 0.01 * v_before);
}

#[test]
fn an_invalid_section_says_why_and_cannot_be_cut() {
    let mut h = harness();
    h.run_steps(2);
    h.get_by_label("New section").click();
    h.run_steps(2);
    // Far outside the bear.
    type_into(&mut h, "Section", "900,900,900,0,0,1,10");
    let why = h
        .state()
        .ed
        .edit
        .as_ref()
        .unwrap()
        .preview
        .clone()
        .unwrap_err();
    assert!(why.contains("miss"), "{why}");
    h.get_by_label_contains("Invalid section");
    // Enter does nothing harmful: no cut, an error message instead.
    h.state_mut().ed.commit_section();
    settle(&mut h);
    assert_eq!(h.state().ed.project().cuts.len(), 0);
    assert!(errors(&h).iter().any(|e| e.contains("cannot cut here")));
}

#[test]
fn a_click_on_the_model_places_the_thinnest_section() {
    use glam::DVec3;
    use screwsplit_core::preview::PickIntent;
    let mut ed = Editor::demo(None).unwrap();
    // The right arm runs along +x near (85, 45, 5): a click from the front (looking -z).
    ed.click(DVec3::new(95.0, 45.0, 500.0), -DVec3::Z, PickIntent::Place);
    assert!(ed.settle(std::time::Duration::from_secs(60)));
    let e = ed.edit.as_ref().expect("a section was placed");
    let n = e.params.section.normal;
    // The thinnest section across an arm is roughly across its axis (±x), not along it.
    assert!(n.x.abs() > 0.8, "normal {n:?}");
    assert!(n.x > 0.0, "the normal points away from the body: {n:?}");
    assert!(e.current(), "the click's answer carries its preview");
    assert!(e.preview.is_ok(), "{:?}", e.preview.as_ref().err());
    assert_eq!(e.part, Some(PartId::Root));
    // A click beside the model selects nothing and places nothing new.
    let placed = e.params;
    ed.click(
        DVec3::new(900.0, 900.0, 500.0),
        -DVec3::Z,
        PickIntent::Select,
    );
    assert!(ed.settle(std::time::Duration::from_secs(60)));
    assert_eq!(ed.selection, Selection::None);
    assert_eq!(ed.edit.as_ref().map(|e| e.params), Some(placed));
}

#[test]
fn save_open_and_export_from_the_editor() {
    use screwsplit_app::editor::DialogKind;
    let dir = crate::support::Scratch::dir("editor-files");
    let mut h = harness();
    h.run_steps(2);
    cut_right_arm(&mut h);
    assert_eq!(leaves(&h).len(), 2);
    assert!(h.state().ed.dirty());
    // Save as (what the dialog returns), then the project is clean.
    let proj = dir.join("bear");
    h.state_mut().file_chosen(DialogKind::SaveAs, proj.clone());
    assert!(!h.state().ed.dirty());
    let proj = proj.with_extension("screwsplit");
    assert!(proj.exists());
    // Export the parts folder.
    let out = dir.join("parts");
    h.state_mut().file_chosen(DialogKind::Export, out.clone());
    settle(&mut h);
    assert_eq!(errors(&h), Vec::<String>::new());
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("assembly.json")).unwrap()).unwrap();
    assert!(manifest.to_string().contains("piece-1"));
    let stls = std::fs::read_dir(&out)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "stl")
        })
        .count();
    assert_eq!(stls, 2);
    // Open the saved project in a fresh editor: the same parts.
    let mut h2 = harness();
    h2.run_steps(1);
    h2.state_mut()
        .file_chosen(DialogKind::OpenProject, proj.clone());
    settle(&mut h2);
    assert_eq!(errors(&h2), Vec::<String>::new());
    assert_eq!(h2.state().ed.leaf_summary(), h.state().ed.leaf_summary());
    assert_eq!(
        h2.state().ed.files.project_path.as_deref(),
        Some(proj.as_path())
    );
    // A broken model is an error message, not a crash, and the bear stays open.
    let bad = dir.join("broken.stl");
    std::fs::write(&bad, b"solid x\nfacet normal 0 0 1\n").unwrap();
    h2.state_mut().file_chosen(DialogKind::OpenModel, bad);
    settle(&mut h2);
    assert!(
        errors(&h2).iter().any(|e| e.contains("broken.stl")),
        "{:?}",
        errors(&h2)
    );
    assert_eq!(h2.state().ed.leaf_summary(), h.state().ed.leaf_summary());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn dragging_the_handles_moves_and_tilts_the_section_and_a_cut_edit_is_one_step() {
    use screwsplit_app::editor::viewport::Handle;
    let mut h = harness();
    h.run_steps(2);
    h.get_by_label("New section").click();
    h.run_steps(2);
    type_into(&mut h, "Section", "85,45,5,1,0,0,30");
    h.run_steps(2);
    let drag = |h: &mut Harness<'static, EditorApp>, which: Handle, by: egui::Vec2| {
        let p0 = h
            .state()
            .view
            .handle_pos(&h.state().ed, which)
            .expect("handle on screen");
        h.drag_at(p0);
        h.run_steps(1);
        let params = |h: &Harness<'static, EditorApp>| h.state().ed.edit.as_ref().map(|e| e.params);
        let mut moved = 0;
        for k in 1..=5 {
            let before = params(h);
            h.hover_at(p0 + by * (k as f32 / 5.0));
            h.run_steps(1);
            // A step that moved the section asks its preview with the coarse check.
            if params(h) != before {
                moved += 1;
                let asked = h.state().ed.edit.as_ref().and_then(|e| e.asked());
                assert_eq!(
                    asked.map(|a| a.detail),
                    Some(screwsplit_core::pipeline::PreviewDetail::Drag),
                    "step {k} of a drag"
                );
            }
        }
        assert!(moved >= 1, "the drag never moved the section");
        h.drop_at(p0 + by);
        h.run_steps(2);
    };
    let s0 = h.state().ed.edit.as_ref().unwrap().params.section;
    // Move: drag the green handle toward the body (screen direction of −n).
    let tip = h
        .state()
        .view
        .handle_pos(&h.state().ed, Handle::Move)
        .unwrap();
    let base = {
        let v = &h.state().view;
        let q = v.camera.project(s0.center_mm, v.size_px).unwrap();
        egui::pos2(v.rect.min.x + q.x as f32, v.rect.min.y + q.y as f32)
    };
    let toward = (base - tip).normalized() * 20.0;
    drag(&mut h, Handle::Move, toward);
    let s1 = h.state().ed.edit.as_ref().unwrap().params.section;
    let d = s1.center_mm - s0.center_mm;
    assert!(
        d.dot(s0.normal) < -1.0,
        "the centre did not move back along the normal: {d:?}"
    );
    assert!(
        (d - s0.normal * d.dot(s0.normal)).length() < 1e-9,
        "moved off the normal"
    );
    assert_eq!(s1.normal, s0.normal);
    // Tilt: the normal turns, the centre stays.
    drag(&mut h, Handle::Tilt, egui::vec2(25.0, 15.0));
    let s2 = h.state().ed.edit.as_ref().unwrap().params.section;
    assert!(s2.normal.dot(s1.normal) < 0.9999, "the normal did not tilt");
    assert!((s2.normal.length() - 1.0).abs() < 1e-12);
    assert_eq!(s2.center_mm, s1.center_mm);
    // Nothing was committed by dragging a new section.
    assert_eq!(h.state().ed.project().cuts.len(), 0);
    // At rest, the preview on screen is the full screwing check (the drag's were coarse).
    settle(&mut h);
    {
        use screwsplit_core::pipeline::PreviewDetail;
        let e = h.state().ed.edit.as_ref().unwrap();
        assert!(
            e.current(),
            "the preview shown is not of the section at rest"
        );
        assert_eq!(e.shown.map(|a| a.detail), Some(PreviewDetail::Full));
        let pv = e.preview.as_ref().expect("a valid preview");
        assert_eq!(pv.detail, PreviewDetail::Full);
    }

    // Cut with the first placement, then drag the cut's handle: one EditCut step.
    type_into(&mut h, "Section", "85,45,5,1,0,0,30");
    h.get_by_label("Cut").click();
    h.run_steps(1);
    settle(&mut h);
    h.get_by_label("Cut 1 (splits root)").click();
    h.run_steps(2);
    let steps = h.state().ed.snap().undo.len();
    drag(&mut h, Handle::Resize, egui::vec2(12.0, 0.0));
    settle(&mut h);
    assert_eq!(errors(&h), Vec::<String>::new());
    let r = h.state().ed.project().cuts[0].params.section.radius_mm;
    assert!((r - 30.0).abs() > 0.5, "radius still {r}");
    assert_eq!(
        h.state().ed.snap().undo.len(),
        steps + 1,
        "a drag is one undo step"
    );
}

#[test]
fn a_colliding_section_shows_its_verdict_and_optimize_frees_it_in_one_step() {
    let mut h = harness();
    h.run_steps(2);
    h.get_by_label("New section").click();
    h.run_steps(2);
    // The belly front with both legs: turning it out sweeps the arms.
    type_into(&mut h, "Section", "45,-100,25,0,0,1,30");
    let shown = h.state().ed.collision_display();
    assert!(shown.collides);
    assert!(!shown.points.is_empty());
    assert!(shown.swept.is_some(), "S is drawn with the preview");
    h.get_by_label_contains("hits the rest while screwed out");
    h.get_by_label("Cut").click();
    settle(&mut h);
    assert_eq!(leaves(&h).len(), 2);
    let undo_before = h.state().ed.snap().undo.len();
    // The built cut says so too; then optimize it.
    h.state_mut().ed.select(Selection::Cut(CutId(1)));
    settle(&mut h);
    h.get_by_label_contains("Built: the piece hits the rest");
    h.get_by_label("Optimize section").click();
    settle(&mut h);
    // The answer becomes one EditCut once applied.
    settle(&mut h);
    let ed = &h.state().ed;
    assert!(errors(&h).is_empty(), "{:?}", errors(&h));
    let snap = ed.snap().clone();
    let out = snap.tree.cut(CutId(1)).expect("cut 1");
    let k = out.info.collision.as_ref().expect("checked");
    assert!(
        !k.collides,
        "the optimized cut still collides: {} mm³",
        k.volume_mm3
    );
    assert_eq!(snap.undo.len(), undo_before + 1);
    assert_eq!(snap.undo.last().map(String::as_str), Some("Edit cut 1"));
    assert!(ed.messages.iter().any(|m| m.text.starts_with("optimized:")));
    h.get_by_label_contains("Built: screws out freely");
    // One undo brings the colliding section back.
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    settle(&mut h);
    let out = h
        .state()
        .ed
        .snap()
        .tree
        .cut(CutId(1))
        .cloned()
        .expect("cut 1");
    assert!(out.info.collision.as_ref().is_some_and(|k| k.collides));
}

#[test]
fn a_cut_pressed_before_the_preview_cuts_only_the_section_pressed_and_a_late_click_is_dropped() {
    use glam::DVec3;
    use screwsplit_core::contour::Section;
    use screwsplit_core::preview::PickIntent;
    let wait = std::time::Duration::from_secs(120);
    let mut ed = Editor::demo(None).unwrap();
    let arm = Section::new(DVec3::new(85.0, 45.0, 5.0), DVec3::X, 30.0).unwrap();
    // Cut pressed at once: it waits for the preview...
    ed.new_section(arm);
    assert!(ed.commit_section(), "the press is taken");
    // ...and the section moves before the preview is back: nothing is cut.
    let moved = Section::new(DVec3::new(80.0, 45.0, 5.0), DVec3::X, 30.0).unwrap();
    ed.edit.as_mut().unwrap().params.section = moved;
    assert!(ed.settle(wait));
    assert!(
        ed.project().cuts.is_empty(),
        "a section that moved after the press was cut"
    );
    let e = ed.edit.as_ref().expect("the edit stays");
    assert_eq!(e.params.section, moved);
    assert!(e.current() && e.preview.is_ok());
    // Pressed again with its preview here: the moved section is cut.
    assert!(ed.commit_section());
    assert!(ed.settle(wait));
    assert_eq!(ed.project().cuts.len(), 1);
    assert_eq!(ed.project().cuts[0].params.section, moved);

    // A click still being answered when the user starts another section is dropped.
    ed.click(DVec3::new(-95.0, 45.0, 500.0), -DVec3::Z, PickIntent::Place);
    let head = Section::new(DVec3::new(0.0, 75.0, 0.0), DVec3::Y, 60.0).unwrap();
    ed.new_section(head);
    assert!(ed.settle(wait));
    assert_eq!(ed.edit.as_ref().map(|e| e.params.section), Some(head));
}

#[test]
fn a_crashed_sessions_recovery_file_waits_for_the_users_answer() {
    use screwsplit_core::document::{Command, Project};
    let wait = std::time::Duration::from_secs(120);
    let dir = crate::support::Scratch::dir("editor-recovery");
    // A crashed session's recovery file: the demo with one rename.
    let mut crashed = Editor::demo(Some(dir.to_path_buf())).unwrap();
    crashed.rename(PartId::Root, "crashed-bear".into());
    assert!(crashed.settle(wait));
    let file = dir.join("recovery.screwsplit");
    let saved = std::fs::read(&file).unwrap();
    std::mem::forget(crashed); // no clean quit
                               // The next start offers it; working before answering does not overwrite it.
    let mut ed = Editor::demo(Some(dir.to_path_buf())).unwrap();
    assert!(ed.files.pending_restore.is_some());
    ed.apply(Command::RenamePart {
        part: PartId::Root,
        name: "new-bear".into(),
    });
    assert!(ed.settle(wait));
    assert_eq!(
        std::fs::read(&file).unwrap(),
        saved,
        "overwritten before the answer"
    );
    // Discard: the recovery file now follows this session.
    ed.discard_restore();
    assert!(ed.settle(wait));
    let now = Project::load(&file).unwrap();
    assert_eq!(
        now.names.get(&PartId::Root).map(String::as_str),
        Some("new-bear")
    );
    ed.quit(wait);
    assert!(!file.exists(), "a clean quit removes it");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_broken_model_opens_with_the_offer_to_repair_it_and_the_repair_is_shown() {
    // `screwsplit elephant.stl`: the editor starts (on the demo) and offers the repairs.
    let model = crate::support::data("elephant_with_holes_cgal_4463t.stl");
    let arg = model.to_string_lossy().into_owned();
    let ed = Editor::open_arg(&arg, None).expect("the editor opens");
    let mut h = Harness::builder()
        .with_size(egui::vec2(1400.0, 900.0))
        .build_ui_state(
            |ui, app: &mut EditorApp| app.ui(ui, false),
            EditorApp::new(ed),
        );
    h.run_steps(2);
    assert!(
        errors(&h).iter().any(|e| e.contains("1353 boundary edges")),
        "{:?}",
        errors(&h)
    );
    h.get_by_label("Solidify and open");
    h.get_by_label("Repair and open").click();
    h.run_steps(2);
    settle(&mut h);
    let snap = h.state().ed.snap().clone();
    assert_eq!(snap.origin.model, arg);
    let report = snap.repair.to_string();
    assert!(report.contains("filled 171 holes"), "{report}");
    assert!(h.state().ed.prompts.failed_open.is_none());
    // The model's facts say what the repair did.
    h.get_by_label("Model").click();
    h.run_steps(2);
    assert!(h.query_by_label_contains("filled 171 holes").is_some());
}

/// The model's Size field (issue 13): typing a size resizes the model and its parts, the
/// fit status follows, undo restores the old size, and the saved project reopens at the
/// new size with the same parts.
#[test]
fn typing_a_size_resizes_the_parts_and_undo_and_a_saved_project_keep_it() {
    use screwsplit_app::editor::DialogKind;
    let dir = crate::support::Scratch::dir("editor-size");
    let mut h = harness();
    h.run_steps(2);
    // One cut through the right arm, so there are parts to follow the size.
    cut_right_arm(&mut h);
    let before = h.state().ed.leaf_summary();
    assert_eq!(before.len(), 2);
    let size = |h: &Harness<'static, EditorApp>| h.state().ed.snap().model_size_mm;
    let fits_all = |h: &Harness<'static, EditorApp>| {
        let s = h.state().ed.snap();
        s.tree
            .leaves()
            .iter()
            .all(|p| s.facts.get(&p.id).is_some_and(|f| f.fits))
    };
    assert!((size(&h) - 300.0).abs() < 1e-6);
    assert!(
        !fits_all(&h),
        "the 300 mm body does not fit 220 × 220 × 250"
    );

    // Type 200 mm into the Size field (in the Model facts) and press Enter: one
    // undoable resize.
    h.get_by_label("Model").click();
    h.run_steps(2);
    type_into(&mut h, "Size", "200 mm");
    h.key_press(Key::Enter);
    h.run_steps(1);
    settle(&mut h);
    assert_eq!(errors(&h), Vec::<String>::new());
    assert!((size(&h) - 200.0).abs() < 1e-6, "{}", size(&h));
    let after = h.state().ed.leaf_summary();
    assert_eq!(after.len(), 2, "the cut follows the model");
    let k3 = (200.0f64 / 300.0).powi(3);
    for (a, b) in after.iter().zip(&before) {
        assert!(
            (a.4 / b.4 - k3).abs() < 0.01,
            "{}: {} vs {}",
            a.0,
            a.4,
            b.4 * k3
        );
    }
    assert!(fits_all(&h), "at 200 mm every part fits");
    h.get_by_label_contains("200 mm across");

    // Undo: the old size and parts come back.
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.run_steps(1);
    settle(&mut h);
    assert!((size(&h) - 300.0).abs() < 1e-6);
    assert_eq!(h.state().ed.leaf_summary(), before);
    assert!(!fits_all(&h));
    h.key_press_modifiers(Modifiers::COMMAND, Key::Y);
    h.run_steps(1);
    settle(&mut h);
    assert_eq!(h.state().ed.leaf_summary(), after);

    // A size that is none is refused with why, and nothing changes.
    type_into(&mut h, "Size", "huge");
    h.key_press(Key::Enter);
    h.run_steps(1);
    settle(&mut h);
    assert!(
        errors(&h).iter().any(|e| e.contains("is not a size")),
        "{:?}",
        errors(&h)
    );
    assert_eq!(h.state().ed.leaf_summary(), after);

    // Saved and reopened: at the new size, with bit-identical parts.
    let proj = dir.join("small-bear.screwsplit");
    h.state_mut().file_chosen(DialogKind::SaveAs, proj.clone());
    let reopened = screwsplit_core::open::open_project_file(&proj).unwrap();
    assert!(
        (reopened
            .tree()
            .root()
            .unwrap()
            .mesh
            .bbox()
            .size()
            .max_element()
            - 200.0)
            .abs()
            < 1e-6
    );
    let ours = h.state().ed.snap().tree.clone();
    for p in reopened.tree().leaves() {
        assert_eq!(
            p.mesh.content_hash(),
            ours.parts[&p.id].mesh.content_hash(),
            "{}: reopened part differs",
            p.id
        );
    }
}

/// "Split to fit" in the editor (issue 13): scale first, plan, the planned sections are
/// shown, Apply adds them as one undo step and every part fits; Discard changes nothing.
#[test]
fn split_to_fit_plans_shows_and_applies_the_cuts_as_one_undo_step() {
    let mut h = harness();
    h.run_steps(2);
    h.get_by_label("Split to fit").click();
    h.run_steps(2);
    type_into(&mut h, "Scale to first", "250");
    h.get_by_label("Plan the cuts").click();
    h.run_steps(1);
    settle(&mut h);
    assert_eq!(errors(&h), Vec::<String>::new());
    assert!((h.state().ed.snap().model_size_mm - 250.0).abs() < 1e-6);
    let (plan, _) = h.state().ed.prompts.split.clone().expect("a plan is shown");
    assert!(plan.complete, "{:?}", plan.unmet);
    assert!(!plan.cuts.is_empty());
    // Shown in the view: one disc per planned cut (no section is being edited).
    let scene = screwsplit_app::editor::scene::build(
        &mut h.state_mut().ed,
        screwsplit_app::editor::camera::UpAxis::Y,
    );
    assert_eq!(scene.discs.len(), plan.cuts.len());
    h.get_by_label_contains(&format!(
        "{} cuts make {} parts",
        plan.cuts.len(),
        plan.parts
    ));

    // Discard: nothing changes.
    h.get_by_label("Discard plan").click();
    h.run_steps(2);
    assert!(h.state().ed.prompts.split.is_none());
    assert_eq!(leaves(&h), vec!["root"]);

    // Plan again and apply: every part fits, one undo step takes all the cuts back.
    h.get_by_label("Plan the cuts").click();
    h.run_steps(1);
    settle(&mut h);
    h.get_by_label("Apply").click();
    h.run_steps(1);
    settle(&mut h);
    assert_eq!(errors(&h), Vec::<String>::new());
    let snap = h.state().ed.snap().clone();
    assert_eq!(snap.tree.leaves().len(), plan.parts);
    assert!(snap
        .tree
        .leaves()
        .iter()
        .all(|p| snap.facts.get(&p.id).is_some_and(|f| f.fits)));
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.run_steps(1);
    settle(&mut h);
    assert_eq!(
        leaves(&h),
        vec!["root"],
        "one undo step removes every planned cut"
    );
    assert!(
        (h.state().ed.snap().model_size_mm - 250.0).abs() < 1e-6,
        "the resize is its own step"
    );
}

/// The printer settings' "Fit-test coupon…" writes the coupon where the dialog points.
#[test]
fn the_coupon_button_writes_the_coupon_folder() {
    use screwsplit_app::editor::DialogKind;
    let dir = crate::support::Scratch::new("editor-coupon");
    let mut h = harness();
    h.run_steps(2);
    h.get_by_label("Printer").click();
    h.run_steps(2);
    h.get_by_label("Fit-test coupon…");
    h.state_mut()
        .file_chosen(DialogKind::Coupon, dir.to_path_buf());
    settle(&mut h);
    assert_eq!(errors(&h), Vec::<String>::new());
    let md = std::fs::read_to_string(dir.join("COUPON.md")).unwrap();
    assert!(md.contains("| 4 | 0.40 |"), "{md}");
    assert!(dir.join("plate-01.3mf").exists());
    assert_eq!(leaves(&h), vec!["root"], "the document is unchanged");
}
