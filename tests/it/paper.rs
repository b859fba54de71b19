//! The paper's segmentation (voxel bounding volume + Booleans) against the exact cut.

use glam::DVec3;
use screwsplit_core::boolean::ManifoldEngine;
use screwsplit_core::collision::CollisionMethod;
use screwsplit_core::contour::Section;
use screwsplit_core::pipeline::{run_cut, CutParams, SegmentationMethod};
use screwsplit_core::tolerance::Tolerances;

use crate::support::*;

type Pair = (
    screwsplit_core::pipeline::CutOutput,
    screwsplit_core::pipeline::CutOutput,
);

/// The exact and the paper's cut of `m` at `s`.
fn both(m: &screwsplit_core::Mesh, s: Section) -> Pair {
    both_at(m, s, None)
}

fn both_at(m: &screwsplit_core::Mesh, s: Section, voxels: Option<usize>) -> Pair {
    let tol = Tolerances::default();
    let mut p = CutParams::new(s);
    p.collision = CollisionMethod::Off;
    p.voxel_resolution = voxels;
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
            "cap triangles: exact {}, paper {}; voxels {:?}",
            e.info.cap_triangles, p.info.cap_triangles, pr.voxels
        );
        for i in 0..2 {
            let (a, b) = (e.split[i].signed_volume(), p.split[i].signed_volume());
            assert!(rel(a, b) < 1e-6, "M{}: exact {a} paper {b}", i + 1);
            assert_solid(&p.split[i], "paper piece");
        }
        assert!(!pr.merged && !pr.incomplete, "{:?}", pr.warnings);
        assert!(e.info.cap_triangles <= p.info.cap_triangles);
        let v = p.bounding_volume.as_ref().expect("V");
        assert_solid(v, "V");
    }
}

#[test]
fn paper_method_agrees_on_the_test_models_or_says_it_merged() {
    let mut compared = 0;
    for (name, repair) in [
        ("triceratops_cgal_5660t.stl", false),
        ("dino_cgal_7828t.stl", false),
    ] {
        let (m, _) = load_300(name, repair);
        for (s, voxels) in limb_sections(&m)
            .into_iter()
            .take(2)
            .flat_map(|s| [(s, 96), (s, 256)])
        {
            let (e, p) = both_at(&m, s, Some(voxels));
            let pr = p.info.paper.as_ref().expect("paper report");
            for piece in &p.split {
                assert_solid(piece, name);
            }
            // The Booleans conserve volume whatever V is.
            let total = p.split[0].signed_volume() + p.split[1].signed_volume();
            assert!(rel(total, m.signed_volume()) < 1e-6, "{name}");
            let d = rel(e.split[0].signed_volume(), p.split[0].signed_volume());
            if pr.merged || pr.incomplete {
                assert!(!pr.warnings.is_empty());
                eprintln!("{name} at {voxels}: {:?}", pr.warnings);
                continue;
            }
            assert!(
                d < 1e-6,
                "{name} {s:?}: M1 differs by {d} ({} vs {}; M1 comps {} M2 comps {}) and the report says nothing",
                e.split[0].signed_volume(),
                p.split[0].signed_volume(),
                screwsplit_core::mesh::report::components(&p.split[0]),
                screwsplit_core::mesh::report::components(&p.split[1])
            );
            assert!(e.info.cap_triangles <= p.info.cap_triangles);
            compared += 1;
        }
    }
    assert!(compared >= 2, "only {compared} sections compared");
}

/// Two square legs 4 mm apart under a slab, cut across one of them.
fn two_legs() -> screwsplit_core::Mesh {
    use screwsplit_core::boolean::BoolOp;
    let mut m = grid_box(
        DVec3::new(-30.0, -20.0, 60.0),
        DVec3::new(30.0, 20.0, 80.0),
        1,
    );
    for x in [-12.0, 2.0] {
        let leg = grid_box(
            DVec3::new(x, -5.0, 10.0),
            DVec3::new(x + 10.0, 5.0, 61.0),
            1,
        );
        m = boolean(&m, &leg, BoolOp::Union);
    }
    m
}

#[test]
fn a_neighbouring_limb_inside_a_voxel_is_reported_merged_and_finer_voxels_fix_it() {
    let m = two_legs();
    let s = Section::new(DVec3::new(-7.0, 0.0, 40.0), -DVec3::Z, 4.0).unwrap();
    let tol = Tolerances::default();
    let mut p = CutParams::new(s);
    p.collision = CollisionMethod::Off;
    p.method = SegmentationMethod::Paper;
    p.voxel_resolution = Some(24); // 3.3 mm voxels across a 4 mm gap
    let coarse = run_cut(&m, &p, &tol, &ManifoldEngine::default()).expect("coarse");
    let r = coarse.info.paper.as_ref().unwrap();
    assert!(r.merged, "{r:?}");
    assert!(
        r.warnings
            .iter()
            .any(|w| w.contains("merge") && w.contains("region")),
        "{:?}",
        r.warnings
    );
    // Both legs went into M1: twice the leg below the cut.
    let leg = 10.0 * 10.0 * 30.0;
    assert!(rel(coarse.split[0].signed_volume(), 2.0 * leg) < 1e-6);
    p.voxel_resolution = Some(128); // 0.6 mm voxels
    let fine = run_cut(&m, &p, &tol, &ManifoldEngine::default()).expect("fine");
    let r = fine.info.paper.as_ref().unwrap();
    assert!(!r.merged, "{r:?}");
    assert!(rel(fine.split[0].signed_volume(), leg) < 1e-9);
}
