//! Click placement: the ball-limited search gives the full search's section on limbs of the
//! test models, and the preview worker answers the latest question without blocking.

use std::sync::Arc;
use std::time::Duration;

use glam::DVec3;
use screwsplit_core::document::PartId;
use screwsplit_core::geom::RigidMotion;
use screwsplit_core::mesh::bvh::Bvh;
use screwsplit_core::pipeline::{CutParams, PreviewDetail};
use screwsplit_core::place::{thinnest_section, thinnest_section_full};
use screwsplit_core::preview::{Answer, PickIntent, PickJob, PickPart, PreviewJob, Previewer};
use screwsplit_core::tolerance::Tolerances;

use crate::support::*;

#[test]
fn a_click_on_a_limb_places_what_the_full_search_places() {
    let tol = Tolerances::default();
    let mut compared = 0;
    for (name, repair) in CLOSED_MODELS.iter().take(3) {
        let m = load_300(name, *repair).0;
        let bvh = Bvh::build(&m);
        for s in limb_sections(&m).into_iter().take(3) {
            // Click the limb from the side, through the section's centre.
            let f = s.frame();
            let origin = s.center_mm + f.u * 1000.0;
            let Some(hit) = bvh.ray_cast(&m, origin, -f.u, 0.0) else {
                continue;
            };
            let a = thinnest_section(&m, &bvh, hit.point, -f.u, &tol).unwrap();
            let b = thinnest_section_full(&m, &bvh, hit.point, -f.u, &tol).unwrap();
            assert!(
                (a.section.center_mm - b.section.center_mm).length() < 1e-9
                    && (a.section.normal - b.section.normal).length() < 1e-9
                    && rel(a.area_mm2, b.area_mm2) < 1e-12,
                "{name}: {:?} vs the full search's {:?}",
                a,
                b
            );
            compared += 1;
        }
    }
    assert!(compared >= 6, "only {compared} limbs compared");
}

#[test]
fn the_preview_worker_answers_the_latest_question() {
    let m = demo_300();
    let key = m.key();
    let mesh = Arc::new(m);
    let tree = {
        let (mm, src) = screwsplit_core::open::load_model("@demo", None, false).unwrap();
        let s = screwsplit_core::document::Session::new(
            screwsplit_core::document::Project::new(src),
            mm,
            screwsplit_core::document::Evaluator::default(),
        )
        .unwrap();
        Arc::new(s.tree().clone())
    };
    let pv = Previewer::spawn();
    // Three previews in a row: the two overtaken are dropped, the last one is answered.
    let mut last = 0;
    for x in [60.0, 70.0, 85.0] {
        let s = screwsplit_core::contour::Section::new(DVec3::new(x, 45.0, 5.0), DVec3::X, 20.0)
            .unwrap();
        last = pv.preview(PreviewJob {
            tree: tree.clone(),
            part: None,
            params: CutParams::new(s),
            detail: PreviewDetail::Full,
        });
    }
    assert!(pv.wait_idle(Duration::from_secs(60)));
    let answers = pv.poll();
    let got: Vec<u64> = answers
        .iter()
        .filter_map(|a| match a {
            Answer::Previewed(seq, _) => Some(*seq),
            _ => None,
        })
        .collect();
    assert_eq!(got.last(), Some(&last), "{got:?}");
    assert!(got.len() <= 2, "overtaken questions were answered: {got:?}");
    match answers.last() {
        Some(Answer::Previewed(_, p)) => {
            assert_eq!(p.params.section.center_mm.x, 85.0);
            assert_eq!(p.part, Ok(PartId::Root));
            let pv = p.preview.as_ref().expect("a valid preview");
            assert_eq!(pv.detail, PreviewDetail::Full);
        }
        other => panic!("{other:?}"),
    }
    // While a section moves, the worker checks the screwing coarsely when asked to.
    let s = screwsplit_core::contour::Section::new(DVec3::new(85.0, 45.0, 5.0), DVec3::X, 20.0)
        .unwrap();
    let seq = pv.preview(PreviewJob {
        tree: tree.clone(),
        part: None,
        params: CutParams::new(s),
        detail: PreviewDetail::Drag,
    });
    assert!(pv.wait_idle(Duration::from_secs(60)));
    match pv.poll().last() {
        Some(Answer::Previewed(got, p)) if *got == seq => {
            let pv = p.preview.as_ref().expect("a valid preview");
            assert_eq!(pv.detail, PreviewDetail::Drag);
            assert!(pv.collision.as_ref().is_some_and(|c| !c.collides));
        }
        other => panic!("{other:?}"),
    }
    // A click through the arm from the front, the part drawn moved by 100 mm in x: the pick
    // undoes the motion, the placement is across the arm and comes with its preview.
    let motion = RigidMotion::translation(DVec3::new(100.0, 0.0, 0.0));
    let seq = pv.pick(PickJob {
        origin: DVec3::new(195.0, 45.0, 500.0),
        dir: -DVec3::Z,
        parts: vec![PickPart {
            id: PartId::Root,
            mesh: mesh.clone(),
            key,
            motion,
        }],
        intent: PickIntent::Place,
        template: CutParams::new(
            screwsplit_core::contour::Section::new(DVec3::ZERO, DVec3::Z, 1.0).unwrap(),
        ),
        detail: PreviewDetail::Full,
    });
    assert!(pv.wait_idle(Duration::from_secs(60)));
    let picked = pv
        .poll()
        .into_iter()
        .find_map(|a| match a {
            Answer::Picked(p) if p.seq == seq => Some(p),
            _ => None,
        })
        .expect("the pick's answer");
    let hit = picked.hit.expect("the ray hits the arm");
    assert!((hit.point_mm.x - 95.0).abs() < 1e-6, "{:?}", hit.point_mm);
    let pl = picked
        .placement
        .expect("a placement")
        .expect("a valid placement");
    assert!(pl.section.normal.x > 0.8, "{:?}", pl.section.normal);
    let preview = picked.preview.expect("the placed section's preview");
    assert!(preview.preview.is_ok());
    assert_eq!(preview.params.section, pl.section);
    // Nothing under the ray: no hit, nothing placed.
    let seq = pv.pick(PickJob {
        origin: DVec3::new(1000.0, 1000.0, 500.0),
        dir: -DVec3::Z,
        parts: vec![PickPart {
            id: PartId::Root,
            mesh,
            key,
            motion: RigidMotion::IDENTITY,
        }],
        intent: PickIntent::Place,
        template: CutParams::new(
            screwsplit_core::contour::Section::new(DVec3::ZERO, DVec3::Z, 1.0).unwrap(),
        ),
        detail: PreviewDetail::Full,
    });
    assert!(pv.wait_idle(Duration::from_secs(60)));
    let miss = pv
        .poll()
        .into_iter()
        .find_map(|a| match a {
            Answer::Picked(p) if p.seq == seq => Some(p),
            _ => None,
        })
        .unwrap();
    assert!(miss.hit.is_none() && miss.placement.is_none());
}
