//! The paper's segmentation (voxel bounding volume + Booleans) against the exact cut.

use glam::DVec3;
use screwsplit_core::boolean::ManifoldEngine;
use screwsplit_core::collision::CollisionMethod;
use screwsplit_core::contour::Section;
use screwsplit_core::pipeline::{run_cut, CutParams, SegmentationMethod};
use screwsplit_core::tolerance::Tolerances;

use crate::support::*;

fn both(
    m: &screwsplit_core::Mesh,
    s: Section,
) -> (
    screwsplit_core::pipeline::CutOutput,
    screwsplit_core::pipeline::CutOutput,
) {
    let tol = Tolerances::default();
    let mut p = CutParams::new(s);
    p.collision = CollisionMethod::Off;
    let exact = run_cut(m, &p, &tol, &ManifoldEngine::default()).expect("exact");
    p.method = SegmentationMethod::Paper;
    let paper = run_cut(m, &p, &tol, &ManifoldEngine::default()).expect("paper");
    (exact, paper)
}

#[test]
fn paper_method_gives_the_exact_cuts_parts_on_the_demo() {
    let m = demo_300();
    for s in [
        Section::new(DVec3::new(85.0, 45.0, 5.0), DVec3::X, 20.0).unwrap(),
        Section::new(DVec3::new(0.0, 75.0, 0.0), DVec3::Y, 60.0).unwrap(),
    ] {
        let (e, p) = both(&m, s);
        let pr = p.info.paper.as_ref().expect("paper report");
        eprintln!(
            "{pr:?} exact caps {} paper {} t={:?}",
            e.info.cap_triangles, p.info.cap_triangles, p.info.timings_ms
        );
        for i in 0..2 {
            let (a, b) = (e.split[i].signed_volume(), p.split[i].signed_volume());
            eprintln!("vol {i}: {a} {b} rel {}", rel(a, b));
            assert!(rel(a, b) < 1e-6, "M{}: exact {a} paper {b}", i + 1);
            assert_solid(&p.split[i], "paper piece");
        }
        assert!(!pr.merged, "{:?}", pr.warnings);
        assert!(e.info.cap_triangles <= p.info.cap_triangles);
        let v = p.bounding_volume.as_ref().expect("V");
        assert_solid(v, "V");
    }
}
