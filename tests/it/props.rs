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
        let p = CutParams::new(s);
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

fn demo_sdf() -> &'static screwsplit_core::sdf::SignedDistance<'static> {
    static S: OnceLock<screwsplit_core::sdf::SignedDistance<'static>> = OnceLock::new();
    S.get_or_init(|| screwsplit_core::sdf::SignedDistance::new(demo()))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, failure_persistence: None, ..ProptestConfig::default() })]
    /// The pseudonormal sign agrees with ray parity, and |d| is the distance to the
    /// nearest vertex or closer.
    #[test]
    fn signed_distance_sign_matches_ray_parity(
        p in (-140.0..140.0f64, -150.0..190.0f64, -80.0..80.0f64)
    ) {
        let m = demo();
        let sdf = demo_sdf();
        let p = DVec3::new(p.0, p.1, p.2);
        let d = sdf.distance(p);
        prop_assume!(d.abs() > 1e-6);
        prop_assert_eq!(d < 0.0, sdf.bvh().contains(m, p), "d = {}", d);
        let nearest_vertex = m.positions.iter().map(|v| (*v - p).length()).fold(f64::INFINITY, f64::min);
        prop_assert!(d.abs() <= nearest_vertex + 1e-9);
    }

    /// Marching tetrahedra on any field whose border is outside gives a closed, oriented
    /// 2-manifold with positive volume.
    #[test]
    fn marching_tetrahedra_is_closed_and_oriented(
        vals in proptest::collection::vec(-1.0..1.0f64, 5 * 5 * 5),
    ) {
        use screwsplit_core::sdf::GridFrame;
        let grid = GridFrame {
            origin_mm: DVec3::ZERO,
            axes: glam::DMat3::IDENTITY,
            min_local_mm: DVec3::ZERO,
            h_mm: 1.0,
            corners: [7, 7, 7],
        };
        let mut field = vec![1.0; grid.len()];
        for k in 0..5 {
            for j in 0..5 {
                for i in 0..5 {
                    field[grid.index(i + 1, j + 1, k + 1)] = vals[i + 5 * (j + 5 * k)];
                }
            }
        }
        let m = screwsplit_core::collision::marching_tetrahedra(&grid, &field, 0.0);
        if field.iter().any(|v| *v < 0.0) {
            let rep = MeshReport::of(&m, false, &Tolerances::default());
            prop_assert_eq!(rep.boundary_edges, 0, "{:?}", rep);
            prop_assert_eq!(rep.non_manifold_edges, 0, "{:?}", rep);
            prop_assert_eq!(rep.inconsistent_edges, 0, "{:?}", rep);
            prop_assert!(m.signed_volume() > 0.0);
        } else {
            prop_assert!(m.is_empty());
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 8, failure_persistence: None, ..ProptestConfig::default() })]
    /// The collision check does not depend on where the scene sits: turning and moving
    /// the cut model, section and all, gives the same verdict and nearly the same volume.
    #[test]
    fn revolve_check_is_invariant_under_rigid_motion(
        angles in (-3.0..3.0f64, -3.0..3.0f64, -3.0..3.0f64),
        shift in (-50.0..50.0f64, -50.0..50.0f64, -50.0..50.0f64),
    ) {
        use screwsplit_core::collision::{self, CollisionMethod};
        let m = demo();
        let tol = Tolerances::default();
        let s = Section::new(DVec3::new(45.0, -100.0, 25.0), DVec3::Z, 30.0).unwrap();
        let rot = glam::DMat3::from_euler(glam::EulerRot::XYZ, angles.0, angles.1, angles.2);
        let t = DVec3::new(shift.0, shift.1, shift.2);
        let mut moved = m.clone();
        moved.transform(rot, t);
        let s2 = Section::new(rot * s.center_mm + t, rot * s.normal, s.radius_mm).unwrap();
        let mut results = Vec::new();
        for (mesh, sec) in [(m, s), (&moved, s2)] {
            let mut p = CutParams::new(sec);
            p.collision = CollisionMethod::Off;
            let out = run_cut(mesh, &p, &tol, &ManifoldEngine::default()).unwrap();
            let motion = collision::Motion::of(&out.info.connector, out.info.normal);
            let c = collision::check(&out.split[0], &out.split[1], &motion, CollisionMethod::Revolve, &ManifoldEngine::default()).unwrap();
            results.push(c.report);
        }
        prop_assert_eq!(results[0].collides, results[1].collides);
        prop_assert!(rel(results[0].volume_mm3, results[1].volume_mm3) < 0.05, "{} vs {}", results[0].volume_mm3, results[1].volume_mm3);
    }
}
