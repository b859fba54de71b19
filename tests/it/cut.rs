//! The acceptance cut on every closed test model: a limb, then a second cut on the
//! remainder; every part a clean solid; volumes conserved by the split and by the threads.

use screwsplit_core::boolean::{BoolOp, BooleanEngine, ManifoldEngine};
use screwsplit_core::connector::{ConnectorKind, ConnectorSpec};
use screwsplit_core::pipeline::{run_cut, CutOutput, CutParams};
use screwsplit_core::tolerance::Tolerances;
use screwsplit_core::Mesh;

use crate::support::*;

fn check_cut(input: &Mesh, out: &CutOutput, what: &str) {
    let [s1, s2] = &out.split;
    let v = input.signed_volume();
    assert!(
        rel(s1.signed_volume() + s2.signed_volume(), v) < 1e-9,
        "{what}: split volumes {} + {} vs {}",
        s1.signed_volume(),
        s2.signed_volume(),
        v
    );
    assert_solid(s1, &format!("{what}: M1"));
    assert_solid(s2, &format!("{what}: M2"));
    assert_solid(&out.m1, &format!("{what}: M1'"));
    assert_solid(&out.m2, &format!("{what}: M2'"));
    let e = ManifoldEngine::default();
    let k = out.info.connector.kind;
    if let (Some(b), ConnectorKind::Bolt | ConnectorKind::Dowel) = (&out.solids.bolt, k) {
        let outside = e.apply(b, s1, BoolOp::Difference).unwrap().signed_volume();
        let added = out.m1.signed_volume() - s1.signed_volume();
        assert!(
            rel(added, outside) < 1e-6,
            "{what}: bolt added {added} vs B−M1 {outside}"
        );
        assert!(outside > 0.0);
    }
    let h = out.solids.hole.as_ref().expect("a hole in M2");
    let inside = e
        .apply(h, s2, BoolOp::Intersection)
        .unwrap()
        .signed_volume();
    let removed = s2.signed_volume() - out.m2.signed_volume();
    assert!(
        rel(removed, inside) < 1e-6,
        "{what}: hole removed {removed} vs H∩M2 {inside}"
    );
    if let Some(stud) = &out.stud {
        assert_solid(stud, &format!("{what}: stud"));
    }
}

/// Cuts the first limb (smallest first) that takes a connector. A limb whose neighbour is
/// too thin for the hole is skipped, as a user would move that section.
fn cut_a_limb(m: &Mesh, what: &str) -> CutOutput {
    let tol = Tolerances::default();
    let mut errors = Vec::new();
    for s in limb_sections(m).into_iter().take(12) {
        let mut p = params(m, ConnectorKind::Bolt);
        p.section = s;
        match run_cut(m, &p, &tol, &ManifoldEngine::default()) {
            Ok(o) => return o,
            Err(e) => errors.push(e.to_string()),
        }
    }
    panic!("{what}: no limb cut worked: {errors:?}");
}

fn params(m: &Mesh, kind: ConnectorKind) -> CutParams {
    CutParams {
        connector: ConnectorSpec {
            kind,
            ..Default::default()
        },
        ..CutParams::new(find_limb_section(m))
    }
}

#[test]
fn limb_then_remainder_on_every_closed_model() {
    for &(name, repair) in CLOSED_MODELS {
        let (m, _) = load_300(name, repair);
        assert_solid(&m, name);
        let o1 = cut_a_limb(&m, name);
        check_cut(&m, &o1, &format!("{name} cut 1"));
        let o2 = cut_a_limb(&o1.m2, name);
        check_cut(&o1.m2, &o2, &format!("{name} cut 2"));
        let r = &o1.info;
        assert!(
            r.r_inscribed_mm >= r.r_k3m_mm - 1e-9,
            "{name}: inscribed R is the larger"
        );
    }
}

#[test]
fn stud_and_dowel_connectors_on_the_demo() {
    let tol = Tolerances::default();
    let m = demo_300();
    for kind in [ConnectorKind::Stud, ConnectorKind::Dowel] {
        let p = params(&m, kind);
        let o = run_cut(&m, &p, &tol, &ManifoldEngine::default()).unwrap();
        assert_eq!(o.info.connector.kind, kind);
        check_cut(&m, &o, &format!("{kind:?}"));
        if kind == ConnectorKind::Stud {
            let stud = o.stud.as_ref().unwrap();
            // Both parts got a hole: both lost volume.
            assert!(o.m1.signed_volume() < o.split[0].signed_volume());
            assert!(o.m2.signed_volume() < o.split[1].signed_volume());
            assert!(stud.signed_volume() > 0.0);
        }
    }
}

#[test]
fn a_thread_too_small_to_print_falls_back_to_a_dowel_and_says_so() {
    let tol = Tolerances::default();
    let m = demo_300();
    let mut p = params(&m, ConnectorKind::Bolt);
    p.connector.bolt_ratio = 0.2; // r = R/5: below M5 on a limb
    let o = run_cut(&m, &p, &tol, &ManifoldEngine::default()).unwrap();
    if 2.0 * 0.2 * o.info.r_inscribed_mm < 5.0 {
        assert_eq!(o.info.connector.kind, ConnectorKind::Dowel);
        assert!(o
            .info
            .connector
            .fallback
            .as_deref()
            .unwrap_or("")
            .contains("dowel"));
        check_cut(&m, &o, "dowel fallback");
    } else {
        panic!(
            "the limb is too thick for this test: R = {}",
            o.info.r_inscribed_mm
        );
    }
}

/// An arch (two legs and a lintel) cut through one leg only: the piece cut off goes up that
/// leg, over the lintel and down the other leg, back across the plane through the other
/// leg's section, to its foot. The exact cut first indexes only the triangles on the
/// plane's positive side; this piece reaches past them, so the flood must start again on
/// the whole mesh. The foot of the cut leg is all that stays below.
#[test]
fn a_piece_reaching_back_across_the_plane_is_cut_whole() {
    use glam::DVec3;
    use screwsplit_core::contour::{self, Section};
    use screwsplit_core::cut::exact_cut;
    let b = |lo: [f64; 3], hi: [f64; 3]| grid_box(DVec3::from(lo), DVec3::from(hi), 4);
    // Legs 20 × 20 × 60 mm at x ∈ [0, 20] and [60, 80]; a lintel 80 × 20 × 20 on top.
    let legs = boolean(
        &b([0.0, 0.0, 0.0], [20.0, 20.0, 65.0]),
        &b([60.0, 0.0, 0.0], [80.0, 20.0, 65.0]),
        BoolOp::Union,
    );
    let arch = boolean(
        &legs,
        &b([0.0, 0.0, 60.0], [80.0, 20.0, 80.0]),
        BoolOp::Union,
    );
    assert_solid(&arch, "arch");
    let tol = Tolerances::default();
    // The plane z = 25 crosses both legs; the section picks the left one's region.
    let s = Section::new(DVec3::new(10.0, 10.0, 25.0), DVec3::Z, 5.0).unwrap();
    let c = contour::compute(&arch, &s, &tol).unwrap();
    assert_eq!(c.regions.len(), 2);
    let region = c.pick_region(&s).unwrap();
    let pieces = exact_cut(&arch, &c, region).unwrap();
    assert_solid(&pieces.m1, "the arch less one foot");
    assert_solid(&pieces.m2, "the foot");
    let foot = 20.0 * 20.0 * 25.0;
    assert!(rel(pieces.m2.signed_volume(), foot) < 1e-12);
    assert!(rel(pieces.m1.signed_volume(), arch.signed_volume() - foot) < 1e-12);
    // The other leg's foot, wholly below the plane, went with the piece.
    assert!(
        pieces.m1.bbox().min.z.abs() < 1e-12,
        "{:?}",
        pieces.m1.bbox()
    );
    assert!(pieces.m2.bbox().max.x <= 20.0 + 1e-12);
}
