//! The shared renderer without egui: a frame drawn into an off-screen framebuffer of a
//! headless GL context (Mesa) with an asymmetric frustum shows the model where that frustum
//! puts it; and after a rename on a 110k-triangle model nothing is rebuilt or re-uploaded.

use std::sync::Arc;
use std::time::Duration;

use glam::{DMat4, DVec3};
use screwsplit_app::editor::camera::UpAxis;
use screwsplit_app::editor::state::Editor;
use screwsplit_core::contour::Section;
use screwsplit_core::document::{Command, PartId};
use screwsplit_core::host::Origin;
use screwsplit_core::Mesh;
use screwsplit_render::headless::{HeadlessGl, Offscreen};
use screwsplit_render::{MeshItem, RenderMesh, Renderer, Scene, View};

use crate::support::*;

const CLEAR: [u8; 4] = [38, 40, 46, 255];

fn gl() -> HeadlessGl {
    HeadlessGl::new().expect("an off-screen GL context (scripts/test.sh installs Mesa's EGL)")
}

/// Pixels that differ from the clear colour, and their mean column and row.
fn coverage(px: &[[u8; 4]], w: usize) -> (usize, f64, f64) {
    let (mut n, mut sx, mut sy) = (0usize, 0.0, 0.0);
    for (i, p) in px.iter().enumerate() {
        let d: i32 = (0..3).map(|k| (p[k] as i32 - CLEAR[k] as i32).abs()).sum();
        if d > 30 {
            n += 1;
            sx += (i % w) as f64;
            sy += (i / w) as f64;
        }
    }
    (n, sx / n.max(1) as f64, sy / n.max(1) as f64)
}

fn bear_scene(m: &Mesh) -> Scene {
    Scene {
        meshes: vec![MeshItem {
            key: m.key(),
            mesh: Arc::new(RenderMesh::new(m)),
            model: DMat4::IDENTITY,
            color: [86, 156, 214, 255],
            highlight: false,
        }],
        ..Scene::default()
    }
}

#[test]
fn an_asymmetric_frustum_frame_off_screen_shows_the_model_where_the_frustum_puts_it() {
    let gl = gl();
    let mut r = Renderer::new(gl.gl.clone()).unwrap();
    let bear = demo_300();
    let scene = bear_scene(&bear);
    let c = bear.bbox().center();
    let view = glam::dcamera::rh::view::look_at_mat4(c + DVec3::Z * 700.0, c, DVec3::Y);
    let (w, h) = (240usize, 200usize);
    let off = Offscreen::new(&r, w as u32, h as u32);
    let frame = |v: View, r: &mut Renderer| off.draw(r, &scene, &v, CLEAR);
    // Symmetric: the bear is in the middle.
    let sym = frame(
        View::frustum(view, -0.35, 0.35, -0.35, 0.35, (10.0, 5000.0)),
        &mut r,
    );
    let (n0, x0, y0) = coverage(&sym, w);
    assert!(n0 > w * h / 20, "the model covers only {n0} pixels");
    assert!(
        (x0 - w as f64 / 2.0).abs() < w as f64 * 0.1,
        "mean column {x0}"
    );
    // An eye's frustum reaching further right and further up (as OpenXR gives per eye):
    // the model moves left and down in the picture.
    let asym = frame(
        View::frustum(view, -0.2, 0.5, -0.15, 0.55, (10.0, 5000.0)),
        &mut r,
    );
    let (n1, x1, y1) = coverage(&asym, w);
    assert!(n1 > w * h / 30, "the model covers only {n1} pixels");
    assert!(x1 < x0 - w as f64 * 0.08, "mean column {x1} vs {x0}");
    assert!(y1 > y0 + h as f64 * 0.08, "mean row {y1} vs {y0}");
    assert_ne!(sym, asym);
    // The model's own colour, lit: bluish pixels.
    let blue = asym.iter().filter(|p| p[2] > p[0] + 40).count();
    assert!(blue > n1 / 2, "{blue} of {n1} pixels are the part's blue");
    assert_eq!(r.uploads(), 1, "one mesh, uploaded once for both frames");
}

#[test]
fn renaming_a_part_of_a_110k_model_rebuilds_and_uploads_nothing() {
    // The demo subdivided once: 110k triangles.
    let (m, mut src) = screwsplit_core::open::load_model("@demo", None, false).unwrap();
    src.repair = false;
    let m = m.subdivided();
    assert!(m.triangle_count() > 100_000);
    let session = screwsplit_core::document::Session::new(
        screwsplit_core::document::Project::new(src),
        m,
        screwsplit_core::document::Evaluator::default(),
    )
    .unwrap();
    let mut ed = Editor::new(
        session,
        Origin {
            model: "@demo".into(),
            ..Origin::default()
        },
        None,
    );
    let gl = gl();
    let mut r = Renderer::new(gl.gl.clone()).unwrap();
    let off = Offscreen::new(&r, 160, 120);
    let view = View::look_at(
        DVec3::new(0.0, 0.0, 900.0),
        DVec3::ZERO,
        DVec3::Y,
        0.8,
        160.0 / 120.0,
        (10.0, 5000.0),
    );
    let wait = Duration::from_secs(180);
    let draw = |ed: &mut Editor, r: &mut Renderer| {
        assert!(ed.settle(wait));
        assert!(ed.meshes.wait_ready(wait));
        let scene = screwsplit_app::editor::scene::build(ed, UpAxis::Y);
        off.draw(r, &scene, &view, CLEAR)
    };
    draw(&mut ed, &mut r);
    ed.new_section(Section::new(DVec3::new(85.0, 45.0, 5.0), DVec3::X, 20.0).unwrap());
    assert!(ed.commit_section());
    let cut = draw(&mut ed, &mut r);
    assert_eq!(ed.snap().tree.leaves().len(), 2);
    let (built, uploads) = (ed.meshes.built(), r.uploads());
    assert_eq!(uploads, 3, "the model, then both parts");
    let before = ed.snap().clone();

    ed.apply(Command::RenamePart {
        part: "1a".parse::<PartId>().unwrap(),
        name: "right arm".into(),
    });
    let renamed = draw(&mut ed, &mut r);
    let after = ed.snap().clone();
    assert_eq!(
        after.tree.parts[&"1a".parse::<PartId>().unwrap()].name,
        "right arm"
    );
    // The same meshes, by allocation: nothing was recomputed, rebuilt or uploaded.
    for (id, p) in &before.tree.parts {
        assert!(
            Arc::ptr_eq(&p.mesh, &after.tree.parts[id].mesh),
            "part {id} was rebuilt"
        );
    }
    assert_eq!(
        ed.meshes.built(),
        built,
        "render meshes rebuilt after a rename"
    );
    assert_eq!(r.uploads(), uploads, "GPU meshes uploaded after a rename");
    assert_eq!(renamed, cut, "the frame is the same");

    // Undo the rename and the cut: the earlier meshes come back from the caches.
    ed.undo();
    ed.undo();
    draw(&mut ed, &mut r);
    assert_eq!(ed.snap().tree.leaves().len(), 1);
    assert!(Arc::ptr_eq(
        &before.tree.parts[&PartId::Root].mesh,
        &ed.snap().tree.parts[&PartId::Root].mesh
    ));
    assert_eq!(ed.meshes.built(), built, "undo re-uses the render meshes");
    assert_eq!(r.uploads(), uploads, "undo re-uses the GPU meshes");
    // Redo the cut: the cached cut result, the same parts, nothing new.
    ed.redo();
    draw(&mut ed, &mut r);
    let redone = ed.snap().clone();
    for id in ["1a", "1b"] {
        let id: PartId = id.parse().unwrap();
        assert!(Arc::ptr_eq(
            &before.tree.parts[&id].mesh,
            &redone.tree.parts[&id].mesh
        ));
    }
    assert_eq!(ed.meshes.built(), built);
    assert_eq!(r.uploads(), uploads);
}
