//! Property tests: random sections of the demo never panic, and every cut that succeeds
//! conserves volume and gives closed parts.

use std::sync::OnceLock;

use glam::DVec3;
use proptest::prelude::*;
use screwsplit_core::boolean::ManifoldEngine;
use screwsplit_core::contour::{self, Section};
use screwsplit_core::cut::exact_cut;
use screwsplit_core::mesh::report::MeshReport;
use screwsplit_core::pipeline::{run_cut, CutParams};
use screwsplit_core::tolerance::Tolerances;
use screwsplit_core::Mesh;

use crate::support::*;

fn demo() -> &'static Mesh {
    static M: OnceLock<Mesh> = OnceLock::new();
    M.get_or_init(demo_300)
}

fn section() -> impl Strategy<Value = Section> {
    (
        (-130.0..130.0f64, -140.0..180.0f64, -70.0..70.0f64),
        (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64),
        1.0..80.0f64,
    )
        .prop_filter_map("non-zero normal", |(c, n, r)| {
            Section::new(DVec3::new(c.0, c.1, c.2), DVec3::new(n.0, n.1, n.2), r).ok()
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, failure_persistence: None, ..ProptestConfig::default() })]
    #[test]
    fn random_exact_cuts_conserve_volume_and_close(s in section()) {
        let m = demo();
        let tol = Tolerances::default();
        let Ok(con) = contour::compute(m, &s, &tol) else { return Ok(()) };
        let Ok(r) = con.pick_region(&s) else { return Ok(()) };
        let Ok(p) = exact_cut(m, &con, r) else { return Ok(()) };
        let v = m.signed_volume();
        let (v1, v2) = (p.m1.signed_volume(), p.m2.signed_volume());
        prop_assert!(rel(v1 + v2, v) < 1e-9, "{} + {} vs {}", v1, v2, v);
        prop_assert!(v1 > 0.0 && v2 > 0.0);
        for part in [&p.m1, &p.m2] {
            let rep = MeshReport::of(part, false, &tol);
            prop_assert!(rep.is_closed_manifold(), "{:?}", rep);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, failure_persistence: None, ..ProptestConfig::default() })]
    #[test]
    fn random_threaded_cuts_never_panic_and_close(s in section()) {
        let m = demo();
        let tol = Tolerances::default();
        let p = CutParams { section: s, center_method: Default::default(), voxel_resolution: None, collision: Default::default(), method: Default::default(), connector: Default::default() };
        if let Ok(o) = run_cut(m, &p, &tol, &ManifoldEngine::default()) {
            prop_assert!(rel(o.split[0].signed_volume() + o.split[1].signed_volume(), m.signed_volume()) < 1e-9);
            for part in [&o.m1, &o.m2] {
                let rep = MeshReport::of(part, false, &tol);
                prop_assert!(rep.is_closed_manifold(), "{:?}", rep);
                prop_assert!(rep.signed_volume_mm3 > 0.0);
            }
        }
    }
}
