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
