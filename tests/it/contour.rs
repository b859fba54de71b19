//! Sections and exact cuts on constructed solids: through vertices and edges, with holes,
//! missing the model, grazing a face, and a contour that does not separate.

use glam::DVec3;
use screwsplit_core::boolean::BoolOp;
use screwsplit_core::contour::{self, Section};
use screwsplit_core::cut::exact_cut;
use screwsplit_core::pipeline::{self, CutParams};
use screwsplit_core::tolerance::Tolerances;
use screwsplit_core::Mesh;

use crate::support::*;

fn split(m: &Mesh, c: DVec3, n: DVec3) -> screwsplit_core::Result<(Mesh, Mesh, usize)> {
    let tol = Tolerances::default();
    let s = Section::new(c, n, 15.0).unwrap();
    let con = contour::compute(m, &s, &tol)?;
    let r = con.pick_region(&s)?;
    let holes = con.regions[r].holes.len();
    let p = exact_cut(m, &con, r)?;
    Ok((p.m1, p.m2, holes))
}

#[test]
fn cut_exactly_through_a_row_of_vertices() {
    let b = grid_box(DVec3::ZERO, DVec3::splat(100.0), 10);
    assert!(rel(b.signed_volume(), 1e6) < 1e-12);
    let (m1, m2, _) = split(&b, DVec3::new(50.0, 50.0, 50.0), DVec3::Z).unwrap();
    assert_solid(&m1, "upper half");
    assert_solid(&m2, "lower half");
    assert!(
        rel(m1.signed_volume(), 5e5) < 1e-12,
        "{}",
        m1.signed_volume()
    );
    assert!(rel(m2.signed_volume(), 5e5) < 1e-12);
    // The plane passes through vertices: no new vertex is made, so counts are exact.
    // Upper half: 5 of 10 side rows, the top face, the cap (any triangulation of 40 ring
    // points in a square: 38 triangles + interior; the ring lies on the box's edges).
    let tol = Tolerances::default();
    let s = Section::new(DVec3::new(50.0, 50.0, 50.0), DVec3::Z, 1.0).unwrap();
    let con = contour::compute(&b, &s, &tol).unwrap();
    assert_eq!(con.loops.len(), 1);
    assert_eq!(con.loops[0].nodes.len(), 40);
    assert!((con.loops[0].area_mm2 - 1e4).abs() < 1e-9);
}

#[test]
fn cut_along_a_diagonal_through_edges_and_vertices() {
    let b = grid_box(DVec3::ZERO, DVec3::splat(100.0), 10);
    let n = DVec3::new(1.0, -1.0, 0.0);
    let (m1, m2, _) = split(&b, DVec3::new(50.0, 50.0, 50.0), n).unwrap();
    assert_solid(&m1, "wedge 1");
    assert_solid(&m2, "wedge 2");
    assert!(rel(m1.signed_volume(), 5e5) < 1e-9);
    assert!(rel(m1.signed_volume() + m2.signed_volume(), 1e6) < 1e-12);
}

#[test]
fn tube_section_has_a_hole_and_conserves_volume() {
    let outer = cylinder(30.0, 0.0, 100.0, 96);
    let inner = cylinder(12.0, -10.0, 110.0, 96);
    let tube = boolean(&outer, &inner, BoolOp::Difference);
    let v = tube.signed_volume();
    // The centre of the section is in the hole: the region is found within the brush.
    let (m1, m2, holes) = split(&tube, DVec3::new(0.0, 0.0, 37.0), DVec3::Z).unwrap();
    assert_eq!(holes, 1);
    assert_solid(&m1, "tube top");
    assert_solid(&m2, "tube bottom");
    assert!(rel(m1.signed_volume() + m2.signed_volume(), v) < 1e-9);
    assert!(rel(m1.signed_volume(), v * 0.63) < 1e-9);
}

#[test]
fn sections_that_miss_or_graze_are_refused_in_words() {
    let b = grid_box(DVec3::ZERO, DVec3::splat(100.0), 4);
    let e = split(&b, DVec3::new(50.0, 50.0, 150.0), DVec3::Z)
        .unwrap_err()
        .to_string();
    assert!(e.contains("does not cross"), "{e}");
    // The plane crosses, but far from the centre (brush 15 mm).
    let e = split(&b, DVec3::new(300.0, 50.0, 50.0), DVec3::Z)
        .unwrap_err()
        .to_string();
    assert!(e.contains("misses the model") && e.contains("brush"), "{e}");
    // On the top face: the section only touches.
    let tol = Tolerances::default();
    let p = CutParams::new(Section::new(DVec3::new(50.0, 50.0, 100.0), DVec3::Z, 5.0).unwrap());
    let e = pipeline::run_cut(
        &b,
        &p,
        &tol,
        &screwsplit_core::boolean::ManifoldEngine::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("touch") || e.contains("graze") || e.contains("does not cross"),
        "{e}"
    );
}

#[test]
fn a_contour_through_one_side_of_a_ring_does_not_separate() {
    let slab = grid_box(DVec3::ZERO, DVec3::new(100.0, 100.0, 20.0), 4);
    let mut hole = cylinder(30.0, -5.0, 25.0, 64);
    hole.transform(glam::DMat3::IDENTITY, DVec3::new(50.0, 50.0, 0.0));
    let ring = boolean(&slab, &hole, BoolOp::Difference);
    let e = split(&ring, DVec3::new(35.0, 12.0, 10.0), DVec3::X)
        .unwrap_err()
        .to_string();
    assert!(e.contains("does not separate"), "{e}");
}

#[test]
fn exact_cut_keeps_untouched_triangles_bit_identical() {
    let m = demo_300();
    let tol = Tolerances::default();
    let s = find_limb_section(&m);
    let con = contour::compute(&m, &s, &tol).unwrap();
    let r = con.pick_region(&s).unwrap();
    let crossed: usize = con.region_loops(r).map(|l| l.triangles.len()).sum();
    let p = exact_cut(&m, &con, r).unwrap();
    let key = |t: [DVec3; 3]| t.map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()]);
    let mut out = std::collections::HashSet::new();
    for part in [&p.m1, &p.m2] {
        for t in 0..part.triangles.len() {
            out.insert(key(part.corners(t)));
        }
    }
    let kept = (0..m.triangles.len())
        .filter(|&t| out.contains(&key(m.corners(t))))
        .count();
    assert_eq!(
        kept,
        m.triangles.len() - crossed,
        "every uncrossed triangle is kept exactly"
    );
}

#[test]
fn the_section_text_parses_and_prints_one_way_everywhere() {
    use screwsplit_core::contour::Section;
    let s = Section::parse("85, 45,5 ,2,0,0").unwrap();
    assert_eq!(s.center_mm, glam::DVec3::new(85.0, 45.0, 5.0));
    assert_eq!(s.normal, glam::DVec3::X, "the normal is normalised");
    assert_eq!(s.radius_mm, Section::DEFAULT_RADIUS_MM);
    assert_eq!(s.to_string(), "85,45,5,1,0,0,20");
    let t = Section::parse("-0.0001,1.23456,-7,0,0,-3,12.5").unwrap();
    assert_eq!(t.to_string(), "0,1.235,-7,0,0,-1,12.5");
    assert_eq!(
        Section::parse(&t.to_string()).unwrap().to_string(),
        t.to_string()
    );
    for (bad, why) in [
        ("1,2,3", "six or seven"),
        ("a,b,c,d,e,f", "must be numbers"),
        ("0,0,0,0,0,0", "normal is zero"),
        ("0,0,0,0,0,1,-4", "positive"),
        ("0,0,0,0,0,1,nan", "positive"),
        ("1,2,3,4,5,6,7,8", "six or seven"),
    ] {
        let e = Section::parse(bad).unwrap_err().to_string();
        assert!(e.contains(why), "{bad}: {e}");
    }
    // A long text is not repeated in full in the message.
    let long = "1,".repeat(2000);
    let e = Section::parse(&long).unwrap_err().to_string();
    assert!(e.len() < 300, "{} characters", e.len());
}
