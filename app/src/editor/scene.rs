//! The desktop's scene: the editor's state as plain data for the shared renderer — parts,
//! the collision region I and the swept volume S, the build volume, the section disc, the
//! contour C, the circle R and the centre O.

use glam::DVec3;

use screwsplit_core::geom::PlaneFrame;
use screwsplit_render::{Disc, Marker, MeshItem, Polyline, Scene};

use super::camera::UpAxis;
use super::edit::Selection;
use super::state::Editor;

use screwsplit_render::style;
pub use screwsplit_render::style::{COLLISION_RED, PALETTE};

/// The scene of `ed` with the model's up axis `up`. Asks for the render meshes it needs;
/// a part whose render mesh is not built yet is left out of this frame.
pub fn build(ed: &mut Editor, up: UpAxis) -> Scene {
    let snap = ed.snap().clone();
    let mut scene = Scene::default();
    let selected = match ed.selection {
        Selection::Part(id) => Some(id),
        _ => None,
    };
    for (i, p) in snap.tree.leaves().into_iter().enumerate() {
        if !ed.view.visible(p.id) {
            continue;
        }
        let Some(mesh) = ed.meshes.want(p.key, &p.mesh) else {
            continue;
        };
        let fits = snap.facts.get(&p.id).is_none_or(|f| f.fits);
        scene.meshes.push(MeshItem {
            key: p.key,
            mesh,
            model: ed.part_motion(p.id).matrix(),
            color: style::part_color(i, fits),
            highlight: selected.is_some_and(|s| snap.tree.is_under(p.id, s)),
        });
    }
    // The collision region I (red), then the swept set S (translucent, drawn last).
    let shown = ed.collision_display();
    let m = ed.edit_motion();
    if let Some(r) = &shown.region {
        if let Some(mesh) = ed.meshes.want(r.key, &r.mesh) {
            scene.meshes.push(MeshItem {
                key: r.key,
                mesh,
                model: m.matrix(),
                color: COLLISION_RED,
                highlight: true,
            });
        }
    }
    if let Some(s) = &shown.swept {
        if let Some(mesh) = ed.meshes.want(s.key, &s.mesh) {
            let c = if shown.collides {
                [255, 150, 120, 70]
            } else {
                [150, 200, 255, 70]
            };
            scene.meshes.push(MeshItem {
                key: s.key,
                mesh,
                model: m.matrix(),
                color: c,
                highlight: false,
            });
        }
    }
    build_volume(ed, up, &mut scene);
    section(ed, &mut scene);
    planned_sections(ed, &mut scene);
    for p in &shown.points {
        scene.markers.push(Marker {
            center: m.apply(*p),
            radius_px: 2.5,
            color: [255, 40, 40, 255],
        });
    }
    ed.vr.draw(&mut scene, snap.model_size_mm);
    scene
}

/// The build volume as a wire box standing under the model's centre on its lowest point.
fn build_volume(ed: &Editor, up: UpAxis, scene: &mut Scene) {
    let snap = ed.snap();
    if snap.tree.root().is_none() {
        return;
    }
    let b = snap.model_box;
    let [w, d, h] = snap.project.printer.build_volume_mm;
    let c = b.center();
    let (lo, hi) = match up {
        UpAxis::Y => (
            DVec3::new(c.x - w / 2.0, b.min.y, c.z - d / 2.0),
            DVec3::new(c.x + w / 2.0, b.min.y + h, c.z + d / 2.0),
        ),
        UpAxis::Z => (
            DVec3::new(c.x - w / 2.0, c.y - d / 2.0, b.min.z),
            DVec3::new(c.x + w / 2.0, c.y + d / 2.0, b.min.z + h),
        ),
    };
    let corner = |i: u8| {
        DVec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        )
    };
    for i in 0u8..8 {
        for bit in [1u8, 2, 4] {
            if i & bit == 0 {
                scene.lines.push(Polyline {
                    points: vec![corner(i), corner(i | bit)],
                    closed: false,
                    color: [110, 120, 135, 255],
                    width_px: 1.0,
                });
            }
        }
    }
}

/// "Split to fit"'s planned sections, until Apply or Discard: an orange disc and rim each.
fn planned_sections(ed: &Editor, scene: &mut Scene) {
    let Some((plan, _)) = &ed.prompts.split else {
        return;
    };
    for c in &plan.cuts {
        let s = c.params.section;
        scene.discs.push(Disc {
            center: s.center_mm,
            normal: s.normal,
            radius_mm: s.radius_mm,
            color: [255, 150, 40, 70],
        });
        let f = PlaneFrame::new(s.center_mm, s.normal);
        scene.lines.push(Polyline {
            points: (0..64)
                .map(|i| {
                    let a = i as f64 / 64.0 * std::f64::consts::TAU;
                    s.center_mm + (f.u * a.cos() + f.v * a.sin()) * s.radius_mm
                })
                .collect(),
            closed: true,
            color: [255, 150, 40, 255],
            width_px: 2.0,
        });
    }
}

/// The section disc, the contour C (the chosen region yellow), the circle R and the
/// centre O, where the edited part is drawn.
fn section(ed: &Editor, scene: &mut Scene) {
    let Some(e) = &ed.edit else { return };
    let m = ed.edit_motion();
    let s = e.params.section;
    let valid = e.preview.is_ok();
    let n = m.apply_dir(s.normal);
    let fill = if valid {
        [90, 200, 255, 40]
    } else {
        [255, 90, 90, 40]
    };
    scene.discs.push(Disc {
        center: m.apply(s.center_mm),
        normal: n,
        radius_mm: s.radius_mm,
        color: fill,
    });
    let circle = |c: DVec3, r: f64, k: usize| -> Vec<DVec3> {
        let f = PlaneFrame::new(c, s.normal);
        (0..k)
            .map(|i| {
                let a = i as f64 / k as f64 * std::f64::consts::TAU;
                m.apply(c + (f.u * a.cos() + f.v * a.sin()) * r)
            })
            .collect()
    };
    scene.lines.push(Polyline {
        points: circle(s.center_mm, s.radius_mm, 64),
        closed: true,
        color: [fill[0], fill[1], fill[2], 255],
        width_px: 1.5,
    });
    let Ok(pv) = &e.preview else { return };
    for (li, l) in pv.loops.iter().enumerate() {
        let chosen = pv.region_loops.contains(&li);
        scene.lines.push(Polyline {
            points: l.iter().map(|p| m.apply(*p)).collect(),
            closed: true,
            color: if chosen {
                style::CONTOUR
            } else {
                style::OTHER_LOOPS
            },
            width_px: if chosen { 2.5 } else { 1.0 },
        });
    }
    scene.lines.push(Polyline {
        points: circle(pv.center_mm, pv.radius_mm, 48),
        closed: true,
        color: style::CENTER,
        width_px: 1.5,
    });
    scene.markers.push(Marker {
        center: m.apply(pv.center_mm),
        radius_px: 4.0,
        color: style::CENTER,
    });
}
