//! The editor's panels: menu bar, toolbar, parts tree, inspector, history, status bar and
//! the modal prompts. Each is a function of (`&mut Ui`, the editor); none touches GL.

use egui::{Color32, RichText};
use glam::DVec3;

use screwsplit_core::center::CenterMethod;
use screwsplit_core::collision::{CollisionMethod, CollisionReport};
use screwsplit_core::connector::{BoltSide, ConnectorKind};
use screwsplit_core::contour::Section;
use screwsplit_core::document::{Command, PartKind, PrinterSettings};
use screwsplit_core::paper;
use screwsplit_core::pipeline::{CutParams, SegmentationMethod};

use super::state::{EditTarget, Editor, Selection, Work};
use super::Ui as EditorUi;

/// Printer build-volume presets, mm.
pub const PRINTER_PRESETS: [(&str, [f64; 3]); 4] = [
    ("180 × 180 × 180 (mini)", [180.0, 180.0, 180.0]),
    ("220 × 220 × 250 (Prusa MK/Ender)", [220.0, 220.0, 250.0]),
    ("250 × 210 × 220 (Prusa MK4)", [250.0, 210.0, 220.0]),
    ("256 × 256 × 256 (Bambu X1/P1)", [256.0, 256.0, 256.0]),
];

/// Parses "cx,cy,cz,nx,ny,nz[,r]" (the CLI's `--section`) into a section; `radius_mm` is
/// kept when the text gives none.
pub fn parse_section(text: &str, radius_mm: f64) -> Result<Section, String> {
    let v: Result<Vec<f64>, _> = text.split(',').map(|s| s.trim().parse::<f64>()).collect();
    let v = v.map_err(|_| "write six or seven numbers: cx,cy,cz,nx,ny,nz[,r]".to_string())?;
    if v.len() != 6 && v.len() != 7 {
        return Err("write six or seven numbers: cx,cy,cz,nx,ny,nz[,r]".into());
    }
    let r = v.get(6).copied().unwrap_or(radius_mm);
    Section::new(
        DVec3::new(v[0], v[1], v[2]),
        DVec3::new(v[3], v[4], v[5]),
        r,
    )
    .map_err(|e| e.to_string())
}

/// The text form of a section (see [`parse_section`]).
pub fn format_section(s: &Section) -> String {
    let f = |x: f64| {
        let t = format!("{x:.3}");
        let t = t.trim_end_matches('0').trim_end_matches('.').to_string();
        if t == "-0" {
            "0".into()
        } else {
            t
        }
    };
    format!(
        "{},{},{},{},{},{},{}",
        f(s.center_mm.x),
        f(s.center_mm.y),
        f(s.center_mm.z),
        f(s.normal.x),
        f(s.normal.y),
        f(s.normal.z),
        f(s.radius_mm)
    )
}

/// The parts tree and the history list (left panel).
pub fn parts_tree(ui: &mut egui::Ui, ed: &mut Editor) {
    ui.heading("Parts");
    egui::ScrollArea::vertical()
        .id_salt("tree")
        .max_height(ui.available_height() * 0.6)
        .show(ui, |ui| {
            part_node(ui, ed, "root", 0);
        });
    ui.separator();
    ui.heading("Cuts");
    let cuts: Vec<(u32, String)> = ed
        .project
        .cuts
        .iter()
        .map(|c| (c.id, c.target.clone()))
        .collect();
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
    ui.separator();
    ui.heading("History");
    egui::ScrollArea::vertical()
        .id_salt("history")
        .show(ui, |ui| {
            ui.label(RichText::new("Opened").weak());
            let (undo, redo) = ed.history.clone();
            for l in &undo {
                ui.label(l);
            }
            for l in &redo {
                ui.label(RichText::new(format!("(undone) {l}")).weak());
            }
        });
}

fn part_node(ui: &mut egui::Ui, ed: &mut Editor, id: &str, depth: usize) {
    let Some(p) = ed.tree.parts.get(id) else {
        return;
    };
    let name = p.name.clone();
    let children = p.children.clone();
    let kind = p.kind;
    let leaf = children.is_empty();
    ui.horizontal(|ui| {
        ui.add_space(depth as f32 * 12.0);
        if leaf {
            let mut shown = !ed.hidden.contains(id);
            if ui
                .checkbox(&mut shown, "")
                .on_hover_text("show / hide")
                .changed()
            {
                if shown {
                    ed.hidden.remove(id);
                } else {
                    ed.hidden.insert(id.to_string());
                }
            }
        }
        let icon = match (kind, leaf) {
            (PartKind::Stud, _) => "stud ·",
            (_, true) => "",
            (_, false) => "+",
        };
        let sel = ed.selection == Selection::Part(id.to_string());
        let label = format!("{icon} {name}").trim().to_string();
        if ui.selectable_label(sel, label).clicked() {
            ed.select(Selection::Part(id.to_string()));
        }
        if let Some(info) = ed.infos.get(id) {
            if info.fits {
                ui.label(RichText::new("fits").color(Color32::from_rgb(90, 200, 120)))
                    .on_hover_text("fits the printer in print orientation");
            } else {
                ui.label(RichText::new("too big").color(Color32::from_rgb(255, 120, 80)))
                    .on_hover_text(format!(
                        "{:.0} × {:.0} × {:.0} mm in print orientation; cut it again",
                        info.print_size_mm.x, info.print_size_mm.y, info.print_size_mm.z
                    ));
            }
        }
    });
    for c in children {
        part_node(ui, ed, &c, depth + 1);
    }
}

fn connector_fields(ui: &mut egui::Ui, p: &mut CutParams) {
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
                .add(egui::DragValue::new(&mut v).range(16..=256).speed(1.0))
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
    let c = &mut p.connector;
    egui::ComboBox::from_label("Connector")
        .selected_text(format!("{:?}", c.kind).to_lowercase())
        .show_ui(ui, |ui| {
            ui.selectable_value(&mut c.kind, ConnectorKind::Bolt, "bolt");
            ui.selectable_value(&mut c.kind, ConnectorKind::Stud, "stud");
            ui.selectable_value(&mut c.kind, ConnectorKind::Dowel, "dowel");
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
                .range(0.2..=0.8)
                .speed(0.005),
        )
        .labelled_by(l.id);
    });
    ui.horizontal(|ui| {
        ui.label("Clearance mm");
        ui.add(
            egui::DragValue::new(&mut c.clearance_mm)
                .range(0.0..=1.5)
                .speed(0.01),
        );
    });
    ui.horizontal(|ui| {
        let mut auto = c.pitch_mm.is_none();
        if ui.checkbox(&mut auto, "ISO pitch").changed() {
            c.pitch_mm = if auto { None } else { Some(2.0) };
        }
        if let Some(pitch) = &mut c.pitch_mm {
            ui.add(
                egui::DragValue::new(pitch)
                    .range(0.5..=6.0)
                    .speed(0.05)
                    .suffix(" mm"),
            );
        }
    });
    ui.horizontal(|ui| {
        let mut auto = c.length_mm.is_none();
        if ui.checkbox(&mut auto, "Auto length").changed() {
            c.length_mm = if auto { None } else { Some(20.0) };
        }
        if let Some(l) = &mut c.length_mm {
            ui.add(
                egui::DragValue::new(l)
                    .range(2.0..=200.0)
                    .speed(0.2)
                    .suffix(" mm"),
            );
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

/// The screwing verdict in words, coloured.
fn verdict(ui: &mut egui::Ui, what: &str, c: &CollisionReport) {
    if c.collides {
        ui.colored_label(
            Color32::from_rgb(255, 110, 90),
            format!(
                "{what}: the piece hits the rest while screwed out ({:.1} mm³{}); try Optimize section",
                c.volume_mm3,
                c.first_contact_mm
                    .map(|f| format!(", first contact after {f:.1} mm"))
                    .unwrap_or_default()
            ),
        );
    } else {
        ui.colored_label(
            Color32::from_rgb(120, 220, 140),
            format!(
                "{what}: screws out freely ({:.1} turns, {} check)",
                c.turns,
                match c.method {
                    CollisionMethod::Swept => "swept-volume",
                    _ => "revolve",
                }
            ),
        );
    }
}

/// The inspector (right panel): the edited section, the selected part, printer settings.
pub fn inspector(ui: &mut egui::Ui, ed: &mut Editor, eu: &mut EditorUi) {
    ui.heading("Inspector");
    let busy = ed.busy();
    if ed.edit.is_none()
        && ui
            .add_enabled(!busy, egui::Button::new("New section"))
            .on_hover_text("or click on the model")
            .clicked()
    {
        ed.new_section_default();
        eu.section_text = None;
    }
    let mut commit = false;
    let mut discard = false;
    let mut remove: Option<u32> = None;
    let mut screw: Option<u32> = None;
    let mut optimize = false;
    let ed_cuts = ed.tree.cuts.clone();
    if eu.section_revision != ed.section_revision {
        eu.section_revision = ed.section_revision;
        eu.section_text = None;
    }
    if let Some(e) = &mut ed.edit {
        ui.separator();
        ui.label(
            RichText::new(match e.target {
                EditTarget::New => "New section".to_string(),
                EditTarget::Cut(id) => format!("Cut {id}"),
            })
            .strong(),
        );
        // The section as text, the CLI's --section syntax.
        let text_id = ui.make_persistent_id("section-text");
        let text = eu
            .section_text
            .get_or_insert_with(|| format_section(&e.params.section));
        // Changed elsewhere (a handle, the optimizer, a script) while the field is idle:
        // show the section as it is.
        if !ui.memory(|m| m.has_focus(text_id))
            && parse_section(text, e.params.section.radius_mm).ok() != Some(e.params.section)
        {
            *text = format_section(&e.params.section);
        }
        let lab = ui.label("Section");
        let r = ui
            .add(
                egui::TextEdit::singleline(text)
                    .id(text_id)
                    .hint_text("cx,cy,cz,nx,ny,nz,r"),
            )
            .labelled_by(lab.id);
        if r.changed() {
            match parse_section(text, e.params.section.radius_mm) {
                Ok(s) => {
                    e.params.section = s;
                    eu.section_error = None;
                }
                Err(m) => eu.section_error = Some(m),
            }
        }
        let text_focused = r.has_focus();
        if let Some(m) = &eu.section_error {
            ui.colored_label(Color32::from_rgb(255, 120, 120), m);
        }
        let before = e.params.section;
        let s = &mut e.params.section;
        ui.horizontal(|ui| {
            ui.label("Center");
            ui.add(
                egui::DragValue::new(&mut s.center_mm.x)
                    .speed(0.5)
                    .prefix("x "),
            );
            ui.add(
                egui::DragValue::new(&mut s.center_mm.y)
                    .speed(0.5)
                    .prefix("y "),
            );
            ui.add(
                egui::DragValue::new(&mut s.center_mm.z)
                    .speed(0.5)
                    .prefix("z "),
            );
        });
        let mut n = s.normal;
        ui.horizontal(|ui| {
            ui.label("Normal");
            ui.add(
                egui::DragValue::new(&mut n.x)
                    .speed(0.01)
                    .range(-1.0..=1.0)
                    .prefix("x "),
            );
            ui.add(
                egui::DragValue::new(&mut n.y)
                    .speed(0.01)
                    .range(-1.0..=1.0)
                    .prefix("y "),
            );
            ui.add(
                egui::DragValue::new(&mut n.z)
                    .speed(0.01)
                    .range(-1.0..=1.0)
                    .prefix("z "),
            );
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
        if e.params.section != before && !text_focused {
            eu.section_text = Some(format_section(&e.params.section));
        }
        if ui
            .button("Flip side")
            .on_hover_text("cut off the other side")
            .clicked()
        {
            e.params.section.normal = -e.params.section.normal;
            eu.section_text = Some(format_section(&e.params.section));
        }
        connector_fields(ui, &mut e.params);
        ui.separator();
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
                let c = &pv.connector;
                ui.label(match c.kind {
                    ConnectorKind::Dowel => {
                        format!("Dowel Ø{:.1} mm, {:.0} mm deep", c.diameter_mm, c.length_mm)
                    }
                    _ => format!(
                        "Thread M{:.0} × {:.2} mm pitch, {:.0} mm long (before the wall check)",
                        c.diameter_mm, c.pitch_mm, c.length_mm
                    ),
                });
                if let Some(f) = &c.fallback {
                    ui.colored_label(Color32::from_rgb(255, 200, 80), f);
                }
                if let Some(k) = &pv.collision {
                    verdict(ui, "Preview", k);
                }
                if ui
                    .add_enabled(!busy, egui::Button::new("Optimize section"))
                    .on_hover_text(
                        "turn the section (the paper's rotation steps), then search nearby, for one that screws out without collision",
                    )
                    .clicked()
                {
                    optimize = true;
                }
            }
            Err(why) => {
                ui.colored_label(
                    Color32::from_rgb(255, 120, 120),
                    format!("Invalid section: {why}"),
                );
            }
        }
        match e.target {
            EditTarget::New => {
                ui.horizontal(|ui| {
                    commit = ui
                        .add_enabled(!busy && e.preview.is_ok(), egui::Button::new("Cut"))
                        .on_hover_text("Enter")
                        .clicked();
                    discard = ui.button("Discard").on_hover_text("Esc").clicked();
                });
            }
            EditTarget::Cut(id) => {
                if let Some((_, out)) = ed_cuts.iter().find(|(c, _)| *c == id) {
                    let c = &out.info.connector;
                    ui.label(match c.kind {
                        ConnectorKind::Dowel => format!(
                            "Built: dowel Ø{:.1} mm, {:.0} mm deep",
                            c.nominal_diameter_mm, c.length_mm
                        ),
                        k => format!(
                            "Built: {} M{:.0} × {:.2}, {:.0} mm, {:.1} turns",
                            if k == ConnectorKind::Stud {
                                "stud"
                            } else {
                                "bolt"
                            },
                            c.nominal_diameter_mm,
                            c.pitch_mm,
                            c.length_mm,
                            c.turns
                        ),
                    });
                    for w in c.warnings.iter().chain(c.fallback.iter()) {
                        ui.colored_label(Color32::from_rgb(255, 200, 80), w);
                    }
                    if let Some(k) = &out.info.collision {
                        verdict(ui, "Built", k);
                    }
                    for w in out.info.paper.iter().flat_map(|p| &p.warnings) {
                        ui.colored_label(Color32::from_rgb(255, 200, 80), w);
                    }
                }
                ui.horizontal(|ui| {
                    if ui
                        .add_enabled(!busy, egui::Button::new("Remove cut"))
                        .clicked()
                    {
                        remove = Some(id);
                    }
                    if ui.button("Preview screwing").clicked() {
                        screw = Some(id);
                    }
                });
                ui.label(
                    RichText::new("Edits apply when you let go; downstream parts recompute.")
                        .weak(),
                );
            }
        }
    }
    if commit {
        let w = eu.waker();
        ed.commit_section(w);
        eu.section_text = None;
    }
    if discard {
        ed.edit = None;
        eu.section_text = None;
    }
    if optimize {
        let w = eu.waker();
        ed.optimize_section(w);
        eu.section_text = None;
    }
    if let Some(id) = remove {
        let w = eu.waker();
        ed.submit(Work::Apply(Command::RemoveCut { id }, None), w);
        ed.edit = None;
        eu.section_text = None;
    }
    if let Some(id) = screw {
        ed.screw = Some(super::state::ScrewPreview { cut: id, t: 0.0 });
    }
    if let Some(sp) = ed.screw {
        if let Some((_, out)) = ed.tree.cuts.iter().find(|(c, _)| *c == sp.cut) {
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
    }

    // The selected part.
    if let Selection::Part(id) = ed.selection.clone() {
        ui.separator();
        let name = ed
            .tree
            .parts
            .get(&id)
            .map(|p| p.name.clone())
            .unwrap_or_default();
        ui.label(RichText::new(format!("Part {name} ({id})")).strong());
        if let Some(info) = ed.infos.get(&id) {
            ui.label(format!("{} triangles", info.triangles));
            ui.label(format!("Volume {:.1} cm³", info.volume_mm3 / 1e3));
            let s = info.bbox.size();
            ui.label(format!("Box {:.1} × {:.1} × {:.1} mm", s.x, s.y, s.z));
            let p = info.print_size_mm;
            ui.label(format!(
                "Print size {:.1} × {:.1} × {:.1} mm: {}",
                p.x,
                p.y,
                p.z,
                if info.fits {
                    "fits"
                } else {
                    "too big for the printer"
                }
            ));
        }
        ui.horizontal(|ui| {
            let rn = ed
                .renaming
                .get_or_insert_with(|| (id.clone(), name.clone()));
            if rn.0 != id {
                *rn = (id.clone(), name.clone());
            }
            let lab = ui.label("Name");
            let r = ui
                .add(egui::TextEdit::singleline(&mut rn.1).desired_width(120.0))
                .labelled_by(lab.id);
            let enter = r.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
            let text = rn.1.clone();
            if (ui.button("Rename").clicked() || enter) && text != name {
                let w = eu.waker();
                ed.submit(
                    Work::Apply(
                        Command::RenamePart {
                            part: id.clone(),
                            name: text,
                        },
                        None,
                    ),
                    w,
                );
            }
        });
        ui.horizontal(|ui| {
            let isolated = ed.isolated.as_deref() == Some(id.as_str());
            if ui.selectable_label(isolated, "Isolate").clicked() {
                ed.isolated = if isolated { None } else { Some(id.clone()) };
            }
            if ui.button("Show all").clicked() {
                ed.hidden.clear();
                ed.isolated = None;
            }
        });
    }

    // Printer settings.
    ui.separator();
    egui::CollapsingHeader::new("Printer")
        .default_open(false)
        .show(ui, |ui| {
            let mut p: PrinterSettings = ed.project.printer;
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
                            .range(20.0..=2000.0)
                            .prefix(format!("{axis} ")),
                    );
                    dragging |= r.dragged();
                }
            });
            ui.horizontal(|ui| {
                ui.label("Default clearance");
                let r = ui.add(
                    egui::DragValue::new(&mut p.default_clearance_mm)
                        .range(0.0..=1.5)
                        .speed(0.01)
                        .suffix(" mm"),
                );
                dragging |= r.dragged();
            });
            if p != ed.project.printer && !dragging && !busy {
                ed.new_connector.clearance_mm = p.default_clearance_mm;
                let w = eu.waker();
                ed.submit(Work::Apply(Command::SetPrinter(p), None), w);
            }
        });
}
