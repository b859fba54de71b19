//! The editor's side panels: the parts tree, cuts and history (left), and the inspector
//! (right): the edited section, its connector, its preview and screwing verdict, the
//! selected part, the printer. Each is a function of (`&mut Ui`, the editor); none touches
//! GL. Buttons record an [`Action`], applied after the panel is drawn.

use egui::{Color32, RichText};

use screwsplit_core::center::CenterMethod;
use screwsplit_core::collision::{CollisionMethod, CollisionReport};
use screwsplit_core::connector::{BoltSide, ConnectorKind};
use screwsplit_core::contour::Section;
use screwsplit_core::document::{CutId, PartId, PartKind, PrinterSettings};
use screwsplit_core::host::Snapshot;
use screwsplit_core::limits;
use screwsplit_core::paper;
use screwsplit_core::pipeline::{CutParams, SegmentationMethod};
use screwsplit_core::repair::RepairOptions;

use super::edit::{EditTarget, SectionEdit, Selection};
use super::state::{Editor, ScrewPreview};
use super::Ui as EditorUi;

/// Printer build-volume presets, mm.
pub const PRINTER_PRESETS: [(&str, [f64; 3]); 4] = [
    ("180 × 180 × 180 (mini)", [180.0, 180.0, 180.0]),
    ("220 × 220 × 250 (Prusa MK/Ender)", [220.0, 220.0, 250.0]),
    ("250 × 210 × 220 (Prusa MK4)", [250.0, 210.0, 220.0]),
    ("256 × 256 × 256 (Bambu X1/P1)", [256.0, 256.0, 256.0]),
];

const RED: Color32 = Color32::from_rgb(255, 120, 120);
const AMBER: Color32 = Color32::from_rgb(255, 200, 80);
const GREEN: Color32 = Color32::from_rgb(90, 200, 120);

/// What a button in a panel asked for.
enum Action {
    Commit,
    Discard,
    Optimize,
    Remove(CutId),
    Screw(CutId),
}

// ---- Left panel ----

/// The parts tree, the cuts and the history list (left panel).
pub fn parts_tree(ui: &mut egui::Ui, ed: &mut Editor) {
    ui.heading("Parts");
    egui::ScrollArea::vertical()
        .id_salt("tree")
        .max_height(ui.available_height() * 0.6)
        .show(ui, |ui| part_node(ui, ed, PartId::Root, 0));
    ui.separator();
    cuts_list(ui, ed);
    ui.separator();
    history_list(ui, ed);
}

fn cuts_list(ui: &mut egui::Ui, ed: &mut Editor) {
    ui.heading("Cuts");
    let cuts: Vec<(CutId, PartId)> = ed.project().cuts.iter().map(|c| (c.id, c.target)).collect();
    if cuts.is_empty() {
        ui.label(RichText::new("no cuts yet").weak());
    }
    for (id, target) in cuts {
        let sel = ed.selection == Selection::Cut(id);
        if ui
            .selectable_label(sel, format!("Cut {id} (splits {target})"))
            .clicked()
        {
            ed.select(Selection::Cut(id));
        }
    }
}

fn history_list(ui: &mut egui::Ui, ed: &Editor) {
    ui.heading("History");
    let snap = ed.snap().clone();
    egui::ScrollArea::vertical()
        .id_salt("history")
        .show(ui, |ui| {
            ui.label(RichText::new("Opened").weak());
            for l in snap.undo.iter() {
                ui.label(l);
            }
            for l in snap.redo.iter() {
                ui.label(RichText::new(format!("(undone) {l}")).weak());
            }
        });
}

fn part_node(ui: &mut egui::Ui, ed: &mut Editor, id: PartId, depth: usize) {
    let snap = ed.snap().clone();
    let Some(p) = snap.tree.parts.get(&id) else {
        return;
    };
    let leaf = p.children.is_empty();
    ui.horizontal(|ui| {
        ui.add_space(depth as f32 * 12.0);
        if leaf {
            let mut shown = !ed.view.hidden.contains(&id);
            if ui
                .checkbox(&mut shown, "")
                .on_hover_text("show / hide")
                .changed()
            {
                if shown {
                    ed.view.hidden.remove(&id);
                } else {
                    ed.view.hidden.insert(id);
                }
            }
        }
        let icon = match (p.kind, leaf) {
            (PartKind::Stud, _) => "stud ·",
            (_, true) => "",
            (_, false) => "+",
        };
        let label = format!("{icon} {}", p.name).trim().to_string();
        if ui
            .selectable_label(ed.selection == Selection::Part(id), label)
            .clicked()
        {
            ed.select(Selection::Part(id));
        }
        if let Some(f) = snap.facts.get(&id) {
            if f.fits {
                ui.label(RichText::new("fits").color(GREEN))
                    .on_hover_text("fits the printer in print orientation");
            } else {
                let s = f.print_size_mm;
                ui.label(RichText::new("too big").color(Color32::from_rgb(255, 120, 80)))
                    .on_hover_text(format!(
                        "{:.0} × {:.0} × {:.0} mm in print orientation; cut it again",
                        s.x, s.y, s.z
                    ));
            }
        }
    });
    for c in &p.children {
        part_node(ui, ed, *c, depth + 1);
    }
}

// ---- Inspector ----

/// The inspector (right panel): the edited section, the selected part, printer settings.
pub fn inspector(ui: &mut egui::Ui, ed: &mut Editor, eu: &mut EditorUi) {
    ui.heading("Inspector");
    let busy = ed.busy();
    failed_open_ui(ui, ed, busy);
    if ed.edit.is_none()
        && ui
            .add_enabled(!busy, egui::Button::new("New section"))
            .on_hover_text("or click on the model")
            .clicked()
    {
        ed.new_section_default();
    }
    let mut actions = Vec::new();
    if ed.edit.is_some() {
        ui.separator();
        section_ui(ui, ed, eu, busy, &mut actions);
    }
    for a in actions {
        match a {
            Action::Commit => {
                ed.commit_section();
            }
            Action::Discard => ed.discard_edit(),
            Action::Optimize => {
                ed.optimize_section();
            }
            Action::Remove(id) => ed.remove_cut(id),
            Action::Screw(id) => ed.view.screw = Some(ScrewPreview { cut: id, t: 0.0 }),
        }
    }
    screw_status_ui(ui, ed);
    if let Selection::Part(id) = ed.selection {
        ui.separator();
        part_ui(ui, ed, id);
    }
    ui.separator();
    model_ui(ui, ed, busy);
    printer_ui(ui, ed, eu, busy);
    split_ui(ui, ed, busy);
}

/// "Split to fit": plan every cut for the printer, shown in the view until Apply (one
/// undo step) or Discard; optionally resize the model first.
fn split_ui(ui: &mut egui::Ui, ed: &mut Editor, busy: bool) {
    egui::CollapsingHeader::new("Split to fit")
        .default_open(ed.prompts.split.is_some())
        .show(ui, |ui| {
            ui.horizontal(|ui| {
                let l = ui.label("Most parts");
                // 0 is "auto": the planner's automatic limit for the model.
                ui.add(
                    egui::DragValue::new(&mut ed.prompts.split_ask.0)
                        .range(0..=*screwsplit_core::limits::FIT_MAX_PARTS.end())
                        .custom_formatter(|n, _| {
                            if n < 0.5 {
                                "auto".into()
                            } else {
                                format!("{n:.0}")
                            }
                        })
                        .custom_parser(|t| match t.trim() {
                            "auto" | "" => Some(0.0),
                            t => t.parse().ok(),
                        }),
                )
                .labelled_by(l.id)
                .on_hover_text("auto: twice the model's box in printer-sized blocks, at least 24");
            });
            ui.horizontal(|ui| {
                let l = ui.label("Scale to first");
                ui.add(
                    egui::TextEdit::singleline(&mut ed.prompts.split_ask.1)
                        .desired_width(90.0)
                        .hint_text("as it is"),
                )
                .labelled_by(l.id)
                .on_hover_text("resize the model before planning: 600 (mm), 60 cm, x2");
            });
            if ui
                .add_enabled(!busy, egui::Button::new("Plan the cuts"))
                .on_hover_text("every part fits the printer, each cut threaded and screwing out freely; Cancel stops it")
                .clicked()
            {
                let (n, scale) = ed.prompts.split_ask.clone();
                ed.plan_split((n > 0).then_some(n), &scale);
            }
            let Some((plan, _)) = ed.prompts.split.clone() else {
                return;
            };
            ui.label(format!(
                "{} cuts make {} parts (at least {} by volume), {} threaded, {} dowels",
                plan.cuts.len(),
                plan.parts,
                plan.lower_bound,
                plan.threads,
                plan.dowels
            ));
            if plan.found_by == screwsplit_core::plan::Search::PlanesOnly {
                ui.weak("found by the planes-only search, which beat the plan through the necks");
            }
            for why in &plan.unmet {
                ui.colored_label(Color32::from_rgb(230, 120, 80), why);
            }
            ui.horizontal(|ui| {
                if ui
                    .add_enabled(!busy && !plan.cuts.is_empty(), egui::Button::new("Apply"))
                    .on_hover_text("add the planned cuts: one undo step; each stays editable")
                    .clicked()
                {
                    ed.apply_split();
                } else if ui.button("Discard plan").clicked() {
                    ed.discard_split();
                }
            });
        });
}

/// A model that could not be opened as it is: open it with the repairs that change the
/// shape, or rebuilt as a solid.
fn failed_open_ui(ui: &mut egui::Ui, ed: &mut Editor, busy: bool) {
    let Some(model) = ed.prompts.failed_open.clone() else {
        return;
    };
    let name = std::path::Path::new(&model)
        .file_name()
        .map_or(model.clone(), |n| n.to_string_lossy().into_owned());
    ui.group(|ui| {
        ui.label(RichText::new(format!("{name} could not be opened as it is.")).strong());
        ui.horizontal_wrapped(|ui| {
            if ui
                .add_enabled(!busy, egui::Button::new("Repair and open"))
                .on_hover_text("fill holes and resolve self-intersections (changes the shape a little)")
                .clicked()
            {
                ed.open_model_with(
                    model.clone(),
                    RepairOptions {
                        repair: true,
                        solidify_voxels: None,
                    },
                );
            }
            if ui
                .add_enabled(!busy, egui::Button::new("Solidify and open"))
                .on_hover_text(format!(
                    "rebuild it as the solid its surface encloses ({SOLIDIFY_DEFAULT_VOXELS} voxels along the longest side)"
                ))
                .clicked()
            {
                ed.open_model_with(
                    model.clone(),
                    RepairOptions {
                        repair: true,
                        solidify_voxels: Some(SOLIDIFY_DEFAULT_VOXELS),
                    },
                );
            }
            if ui.button("Dismiss").clicked() {
                ed.prompts.failed_open = None;
            }
        });
    });
}

/// Voxels the editor's "Solidify and open" uses (the CLI's `--solidify` default).
const SOLIDIFY_DEFAULT_VOXELS: usize = screwsplit_core::repair::solidify::DEFAULT_VOXELS;

/// The model's facts: what it is and what the repair on load did.
fn model_ui(ui: &mut egui::Ui, ed: &mut Editor, busy: bool) {
    let snap = ed.doc.snap().clone();
    egui::CollapsingHeader::new("Model")
        .default_open(!snap.repair.is_empty())
        .show(ui, |ui| {
            let src = &snap.project.source;
            ui.label(format!(
                "{} · {} triangles · {:.0} mm across",
                snap.origin.model,
                ed.doc.snap().tree.parts.get(&PartId::Root).map_or(0, |p| p.mesh.triangles.len()),
                snap.model_size_mm
            ));
            size_ui(ui, ed, &snap, busy);
            let repaired = if snap.repair.is_empty() {
                "nothing to repair".to_string()
            } else {
                snap.repair.to_string()
            };
            ui.label(format!("Repair on load: {repaired}"))
                .on_hover_text("merging, degenerate faces, orientation and shells are fixed on every open; holes, self-intersections and solidify only when asked");
            if src.repair || src.solidify_voxels.is_some() {
                ui.label(
                    RichText::new(match src.solidify_voxels {
                        Some(v) => format!("opened with repair and solidify ({v} voxels)"),
                        None => "opened with repair (holes, self-intersections)".into(),
                    })
                    .weak(),
                );
            }
            let model = snap.origin.model.clone();
            let can_reopen =
                ed.project().cuts.is_empty() && snap.origin.project_file.is_none() && !src.repair;
            if can_reopen
                && ui
                    .add_enabled(!busy, egui::Button::new("Reopen with repair"))
                    .on_hover_text("fill holes and resolve self-intersections")
                    .clicked()
            {
                    ed.open_model_with(
                        model,
                        RepairOptions {
                            repair: true,
                            solidify_voxels: None,
                        },
                    );
            }
        });
}

/// The model's size: a field for the longest extent (mm, cm, in), a factor or the file's
/// units, set by Enter or "Set size" as one undoable command.
fn size_ui(ui: &mut egui::Ui, ed: &mut Editor, snap: &Snapshot, busy: bool) {
    let shown = format!("{:.1} mm", snap.model_size_mm);
    let mut set = None;
    ui.horizontal(|ui| {
        let lab = ui.label("Size");
        let (basis, text) = ed
            .prompts
            .sizing
            .get_or_insert_with(|| (shown.clone(), shown.clone()));
        let r = ui
            .add(egui::TextEdit::singleline(text).desired_width(90.0))
            .labelled_by(lab.id)
            .on_hover_text("the longest side: 300 (mm), 30 cm or 12 in; a factor: x2; or the file's units: cm, inch");
        let enter = r.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
        if (ui.add_enabled(!busy, egui::Button::new("Set size")).clicked() || enter) && !busy {
            set = Some(text.clone());
        } else if !r.has_focus() && *basis != shown {
            // The size changed (undo, another command) while nothing was being typed.
            (*basis, *text) = (shown.clone(), shown.clone());
        }
    });
    if let Some(t) = set {
        if ed.set_size(&t) {
            ed.prompts.sizing = None;
        }
    }
    ui.label(
        RichText::new(format!(
            "scale ×{} from the file's units",
            snap.project.source.scale
        ))
        .weak(),
    );
}

/// The edited section: its text, numbers, connector, preview and buttons.
fn section_ui(
    ui: &mut egui::Ui,
    ed: &mut Editor,
    eu: &mut EditorUi,
    busy: bool,
    actions: &mut Vec<Action>,
) {
    let snap = ed.snap().clone();
    let Some(e) = &mut ed.edit else { return };
    ui.label(
        RichText::new(match e.target {
            EditTarget::New => "New section".to_string(),
            EditTarget::Cut(id) => format!("Cut {id}"),
        })
        .strong(),
    );
    section_text_ui(ui, e, eu);
    section_numbers_ui(ui, &mut e.params.section);
    if ui
        .button("Flip side")
        .on_hover_text("cut off the other side")
        .clicked()
    {
        e.params.section.normal = -e.params.section.normal;
    }
    connector_fields(ui, &mut e.params);
    ui.separator();
    preview_ui(ui, e, busy, actions);
    match e.target {
        EditTarget::New => {
            ui.horizontal(|ui| {
                let ready = !busy && e.preview.is_ok() && e.current();
                if ui
                    .add_enabled(ready, egui::Button::new("Cut"))
                    .on_hover_text("Enter")
                    .clicked()
                {
                    actions.push(Action::Commit);
                }
                if ui.button("Discard").on_hover_text("Esc").clicked() {
                    actions.push(Action::Discard);
                }
            });
        }
        EditTarget::Cut(id) => {
            if let Some(out) = snap.tree.cut(id) {
                built_cut_ui(ui, out);
            }
            ui.horizontal(|ui| {
                if ui
                    .add_enabled(!busy, egui::Button::new("Remove cut"))
                    .clicked()
                {
                    actions.push(Action::Remove(id));
                }
                if ui.button("Preview screwing").clicked() {
                    actions.push(Action::Screw(id));
                }
            });
            ui.label(
                RichText::new("Edits apply when you let go; downstream parts recompute.").weak(),
            );
        }
    }
}

/// The section as text (the CLI's `--section` syntax). While the field has the focus it
/// keeps what is typed; otherwise it shows the section as it is, however it changed.
fn section_text_ui(ui: &mut egui::Ui, e: &mut SectionEdit, eu: &mut EditorUi) {
    let id = ui.make_persistent_id("section-text");
    let focused = ui.memory(|m| m.has_focus(id));
    if !focused || eu.section_text.is_none() {
        eu.section_text = Some(e.params.section.to_string());
        if !focused {
            eu.section_error = None;
        }
    }
    let Some(text) = eu.section_text.as_mut() else {
        return;
    };
    let lab = ui.label("Section");
    let r = ui
        .add(
            egui::TextEdit::singleline(text)
                .id(id)
                .hint_text("cx,cy,cz,nx,ny,nz,r"),
        )
        .labelled_by(lab.id);
    if r.changed() {
        match Section::parse(text) {
            Ok(s) => {
                e.params.section = s;
                eu.section_error = None;
            }
            Err(m) => eu.section_error = Some(m.to_string()),
        }
    }
    if let Some(m) = &eu.section_error {
        ui.colored_label(RED, m);
    }
}

fn section_numbers_ui(ui: &mut egui::Ui, s: &mut Section) {
    ui.horizontal(|ui| {
        ui.label("Center");
        for (v, p) in [
            (&mut s.center_mm.x, "x "),
            (&mut s.center_mm.y, "y "),
            (&mut s.center_mm.z, "z "),
        ] {
            ui.add(egui::DragValue::new(v).speed(0.5).prefix(p));
        }
    });
    let mut n = s.normal;
    ui.horizontal(|ui| {
        ui.label("Normal");
        for (v, p) in [(&mut n.x, "x "), (&mut n.y, "y "), (&mut n.z, "z ")] {
            ui.add(
                egui::DragValue::new(v)
                    .speed(0.01)
                    .range(-1.0..=1.0)
                    .prefix(p),
            );
        }
    });
    if n != s.normal && n.length() > 1e-6 {
        s.normal = n.normalize();
    }
    ui.horizontal(|ui| {
        ui.label("Brush radius");
        ui.add(
            egui::DragValue::new(&mut s.radius_mm)
                .speed(0.5)
                .range(1.0..=5000.0)
                .suffix(" mm"),
        );
    });
}

/// What the live preview says: face, volumes, the connector it would make, the verdict.
fn preview_ui(ui: &mut egui::Ui, e: &SectionEdit, busy: bool, actions: &mut Vec<Action>) {
    if !e.current() {
        ui.horizontal(|ui| {
            ui.spinner();
            ui.label(RichText::new("previewing…").weak());
        });
    }
    match &e.preview {
        Ok(pv) => {
            ui.label(format!(
                "Face {:.0} mm², R = {:.1} mm",
                pv.face_area_mm2, pv.radius_mm
            ));
            ui.label(format!(
                "Cut-off piece {:.1} cm³, remainder {:.1} cm³",
                pv.volumes_mm3[0] / 1e3,
                pv.volumes_mm3[1] / 1e3
            ));
            ui.label(format!("Makes: {}", pv.connector));
            if let Some(f) = &pv.connector.fallback {
                ui.colored_label(AMBER, f);
            }
            if let Some(k) = &pv.collision {
                // While a pointer drags the section the check is coarse; it is redone in
                // full when the pointer is let go.
                let what = match pv.detail {
                    screwsplit_core::pipeline::PreviewDetail::Full => "Preview",
                    screwsplit_core::pipeline::PreviewDetail::Drag => {
                        "Preview (coarse while moving)"
                    }
                };
                verdict(ui, what, k);
            }
            if ui
                .add_enabled(!busy, egui::Button::new("Optimize section"))
                .on_hover_text(
                    "turn the section (the paper's rotation steps), then search nearby, for one that screws out without collision",
                )
                .clicked()
            {
                actions.push(Action::Optimize);
            }
        }
        Err(why) => {
            ui.colored_label(RED, format!("Invalid section: {why}"));
        }
    }
}

/// What a built cut made, its warnings and its verdict.
fn built_cut_ui(ui: &mut egui::Ui, out: &screwsplit_core::pipeline::CutOutput) {
    let c = &out.info.connector;
    ui.label(format!("Built: {c}"));
    for w in c.warnings.iter().chain(c.fallback.iter()) {
        ui.colored_label(AMBER, w);
    }
    match &c.boolean_because {
        None if c.built_by == screwsplit_core::connector::BuiltBy::Construction => {
            ui.weak("joined into the cut face by construction (no Booleans)");
        }
        None => {
            ui.weak("joined by Booleans");
        }
        Some(why) => {
            ui.colored_label(AMBER, format!("joined by Booleans: {why}"));
        }
    }
    if let Some(k) = &out.info.collision {
        verdict(ui, "Built", k);
    }
    for w in out.info.paper.iter().flat_map(|p| &p.warnings) {
        ui.colored_label(AMBER, w);
    }
}

/// The screwing verdict in words (its one wording, [`CollisionReport`]'s), coloured.
fn verdict(ui: &mut egui::Ui, what: &str, c: &CollisionReport) {
    if c.collides {
        ui.colored_label(
            Color32::from_rgb(255, 110, 90),
            format!("{what}: {c}; try Optimize section"),
        );
    } else {
        ui.colored_label(Color32::from_rgb(120, 220, 140), format!("{what}: {c}"));
    }
}

fn connector_fields(ui: &mut egui::Ui, p: &mut CutParams) {
    method_fields(ui, p);
    let c = &mut p.connector;
    egui::ComboBox::from_label("Connector")
        .selected_text(c.kind.noun())
        .show_ui(ui, |ui| {
            for k in [
                ConnectorKind::Bolt,
                ConnectorKind::Stud,
                ConnectorKind::Dowel,
            ] {
                ui.selectable_value(&mut c.kind, k, k.noun());
            }
        });
    egui::ComboBox::from_label("Bolt side")
        .selected_text(match c.bolt_side {
            BoltSide::M1 => "on the cut-off piece",
            BoltSide::M2 => "on the remainder",
        })
        .show_ui(ui, |ui| {
            ui.selectable_value(&mut c.bolt_side, BoltSide::M1, "on the cut-off piece");
            ui.selectable_value(&mut c.bolt_side, BoltSide::M2, "on the remainder");
        });
    ui.horizontal(|ui| {
        let l = ui.label("Bolt ratio");
        ui.add(
            egui::DragValue::new(&mut c.bolt_ratio)
                .range(limits::BOLT_RATIO.inclusive())
                .speed(0.005),
        )
        .labelled_by(l.id);
    });
    ui.horizontal(|ui| {
        ui.label("Clearance mm");
        ui.add(
            egui::DragValue::new(&mut c.clearance_mm)
                .range(limits::CLEARANCE_MM.inclusive())
                .speed(0.01),
        );
    });
    optional_mm(
        ui,
        "ISO pitch",
        &mut c.pitch_mm,
        2.0,
        limits::PITCH_MM.inclusive(),
        0.05,
    );
    optional_mm(
        ui,
        "Auto length",
        &mut c.length_mm,
        20.0,
        limits::LENGTH_MM.inclusive(),
        0.2,
    );
}

/// A value that is automatic (checked) or a number of mm.
fn optional_mm(
    ui: &mut egui::Ui,
    auto_label: &str,
    v: &mut Option<f64>,
    manual: f64,
    range: std::ops::RangeInclusive<f64>,
    speed: f64,
) {
    ui.horizontal(|ui| {
        let mut auto = v.is_none();
        if ui.checkbox(&mut auto, auto_label).changed() {
            *v = if auto { None } else { Some(manual) };
        }
        if let Some(x) = v {
            ui.add(
                egui::DragValue::new(x)
                    .range(range)
                    .speed(speed)
                    .suffix(" mm"),
            );
        }
    });
}

fn method_fields(ui: &mut egui::Ui, p: &mut CutParams) {
    egui::ComboBox::from_label("Center method")
        .selected_text(match p.center_method {
            CenterMethod::Inscribed => "inscribed circle",
            CenterMethod::K3m => "K3M skeleton",
        })
        .show_ui(ui, |ui| {
            ui.selectable_value(
                &mut p.center_method,
                CenterMethod::Inscribed,
                "inscribed circle",
            );
            ui.selectable_value(&mut p.center_method, CenterMethod::K3m, "K3M skeleton");
        });
    egui::ComboBox::from_label("Segmentation")
        .selected_text(match p.method {
            SegmentationMethod::Exact => "exact cut",
            SegmentationMethod::Paper => "paper (voxels + Booleans)",
        })
        .show_ui(ui, |ui| {
            ui.selectable_value(&mut p.method, SegmentationMethod::Exact, "exact cut");
            ui.selectable_value(
                &mut p.method,
                SegmentationMethod::Paper,
                "paper (voxels + Booleans)",
            );
        });
    if p.method == SegmentationMethod::Paper {
        ui.horizontal(|ui| {
            let mut v = p.voxel_resolution.unwrap_or(paper::DEFAULT_RESOLUTION);
            let l = ui.label("Voxels");
            if ui
                .add(
                    egui::DragValue::new(&mut v)
                        .range(limits::VOXELS)
                        .speed(1.0),
                )
                .labelled_by(l.id)
                .changed()
            {
                p.voxel_resolution = Some(v);
            }
        });
    }
    egui::ComboBox::from_label("Collision check")
        .selected_text(collision_name(p.collision))
        .show_ui(ui, |ui| {
            for m in [
                CollisionMethod::Revolve,
                CollisionMethod::Swept,
                CollisionMethod::Off,
            ] {
                ui.selectable_value(&mut p.collision, m, collision_name(m));
            }
        });
}

fn collision_name(m: CollisionMethod) -> &'static str {
    match m {
        CollisionMethod::Revolve => "revolve (fast)",
        CollisionMethod::Swept => "swept volume (paper)",
        CollisionMethod::Off => "off",
    }
}

/// The running screwing animation, in words.
fn screw_status_ui(ui: &mut egui::Ui, ed: &Editor) {
    let Some(sp) = ed.view.screw else { return };
    let Some(out) = ed.snap().tree.cut(sp.cut) else {
        return;
    };
    let c = &out.info.connector;
    ui.label(format!(
        "Unscrewing cut {}: {:.1} turns over {:.0} mm ({}).",
        sp.cut,
        c.turns,
        c.length_mm,
        if c.pitch_mm > 0.0 {
            "threaded"
        } else {
            "pulled straight out"
        }
    ));
    match out.info.collision.as_ref().filter(|k| k.collides) {
        Some(k) => ui.colored_label(
            Color32::from_rgb(255, 110, 90),
            format!(
                "It stops at the first contact, after {:.1} mm of travel.",
                k.first_contact_mm.unwrap_or(0.0)
            ),
        ),
        None => ui.label("No contact on the way out."),
    };
}

/// The selected part: facts, rename, isolate.
fn part_ui(ui: &mut egui::Ui, ed: &mut Editor, id: PartId) {
    let snap = ed.snap().clone();
    let name = snap
        .tree
        .parts
        .get(&id)
        .map(|p| p.name.clone())
        .unwrap_or_default();
    ui.label(RichText::new(format!("Part {name} ({id})")).strong());
    if let Some(f) = snap.facts.get(&id) {
        ui.label(format!("{} triangles", f.triangles));
        ui.label(format!("Volume {:.1} cm³", f.volume_mm3 / 1e3));
        let s = f.bbox.size();
        ui.label(format!("Box {:.1} × {:.1} × {:.1} mm", s.x, s.y, s.z));
        let p = f.print_size_mm;
        ui.label(format!(
            "Print size {:.1} × {:.1} × {:.1} mm: {}",
            p.x,
            p.y,
            p.z,
            if f.fits {
                "fits"
            } else {
                "too big for the printer"
            }
        ));
    }
    let mut rename = None;
    ui.horizontal(|ui| {
        let rn = ed
            .prompts
            .renaming
            .get_or_insert_with(|| (id, name.clone()));
        if rn.0 != id {
            *rn = (id, name.clone());
        }
        let lab = ui.label("Name");
        let r = ui
            .add(egui::TextEdit::singleline(&mut rn.1).desired_width(120.0))
            .labelled_by(lab.id);
        let enter = r.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
        if (ui.button("Rename").clicked() || enter) && rn.1 != name {
            rename = Some(rn.1.clone());
        }
    });
    if let Some(n) = rename {
        ed.rename(id, n);
    }
    ui.horizontal(|ui| {
        let isolated = ed.view.isolated == Some(id);
        if ui.selectable_label(isolated, "Isolate").clicked() {
            ed.view.isolated = if isolated { None } else { Some(id) };
        }
        if ui.button("Show all").clicked() {
            ed.view.show_all();
        }
    });
}

/// The printer: presets, build volume, default clearance (one command when let go).
fn printer_ui(ui: &mut egui::Ui, ed: &mut Editor, eu: &mut EditorUi, busy: bool) {
    egui::CollapsingHeader::new("Printer")
        .default_open(false)
        .show(ui, |ui| {
            let mut p: PrinterSettings = ed.project().printer;
            egui::ComboBox::from_label("Preset")
                .selected_text(
                    PRINTER_PRESETS
                        .iter()
                        .find(|(_, v)| *v == p.build_volume_mm)
                        .map(|(n, _)| *n)
                        .unwrap_or("custom"),
                )
                .show_ui(ui, |ui| {
                    for (n, v) in PRINTER_PRESETS {
                        ui.selectable_value(&mut p.build_volume_mm, v, n);
                    }
                });
            let mut dragging = false;
            ui.horizontal(|ui| {
                for (k, axis) in ["x", "y", "z"].iter().enumerate() {
                    let r = ui.add(
                        egui::DragValue::new(&mut p.build_volume_mm[k])
                            .range(limits::BUILD_VOLUME_MM.inclusive())
                            .prefix(format!("{axis} ")),
                    );
                    dragging |= r.dragged();
                }
            });
            ui.horizontal(|ui| {
                ui.label("Default clearance");
                let r = ui.add(
                    egui::DragValue::new(&mut p.default_clearance_mm)
                        .range(limits::CLEARANCE_MM.inclusive())
                        .speed(0.01)
                        .suffix(" mm"),
                );
                dragging |= r.dragged();
            });
            if p != ed.project().printer && !dragging && !busy {
                ed.set_printer(p);
            }
            if ui
                .add_enabled(!busy, egui::Button::new("Fit-test coupon…"))
                .on_hover_text(
                    "write bolts and holes for clearances 0.1–0.4 mm (M12) to print first",
                )
                .clicked()
            {
                eu.want_dialog = Some(super::DialogKind::Coupon);
            }
        });
}
