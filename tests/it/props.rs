//! Property tests: random sections through the inside of three models never panic, and
//! every cut that succeeds conserves volume and gives closed parts. The tests count the
//! cuts that really happened and fail when fewer than 80% of the sections gave parts, so a
//! pipeline that started refusing everything could not pass them.

use std::cell::Cell;
use std::sync::OnceLock;

use glam::DVec3;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use screwsplit_core::boolean::ManifoldEngine;
use screwsplit_core::contour::{self, Section};
use screwsplit_core::cut::exact_cut;
use screwsplit_core::mesh::bvh::Bvh;
use screwsplit_core::mesh::report::MeshReport;
use screwsplit_core::pipeline::{run_cut, CutParams};
use screwsplit_core::tolerance::Tolerances;
use screwsplit_core::Mesh;

use crate::support::*;

fn demo() -> &'static Mesh {
    static M: OnceLock<Mesh> = OnceLock::new();
    M.get_or_init(demo_300)
}

/// Closed genus-0 test models at 300 mm (no repair needed), with their BVHs.
fn models() -> &'static [(&'static str, Mesh, Bvh)] {
    static M: OnceLock<Vec<(&'static str, Mesh, Bvh)>> = OnceLock::new();
    M.get_or_init(|| {
        ["bear", "triceratops_cgal_5660t.stl", "dino_cgal_7828t.stl"]
            .into_iter()
            .map(|n| {
                let m = load_300(n, false).0;
                let b = Bvh::build(&m);
                (n, m, b)
            })
            .collect()
    })
}

/// A section through a point inside `m`: the centre is drawn in the box and kept only when
/// it is inside the solid; any normal; a brush of 5–80 mm.
fn section_in(m: &'static Mesh, bvh: &'static Bvh) -> impl Strategy<Value = Section> {
    let b = m.bbox();
    (
        (b.min.x..b.max.x, b.min.y..b.max.y, b.min.z..b.max.z),
        (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64),
        5.0..80.0f64,
    )
        .prop_filter_map(
            "a centre inside the model and a non-zero normal",
            move |(c, n, r)| {
                let c = DVec3::new(c.0, c.1, c.2);
                if !bvh.contains(m, c) {
                    return None;
                }
                Section::new(c, DVec3::new(n.0, n.1, n.2), r).ok()
            },
        )
}

/// Runs `cases` cases of `check` over sections of model `k`; returns (cases run, cuts
/// made). `check` returns `Ok(true)` for a cut that was made and checked.
fn count(
    k: usize,
    cases: u32,
    check: impl Fn(&Mesh, Section) -> Result<bool, TestCaseError>,
) -> (u32, u32) {
    let (_, m, bvh) = &models()[k];
    let mut runner = TestRunner::new(Config {
        cases,
        failure_persistence: None,
        max_global_rejects: cases * 50,
        ..Config::default()
    });
    let (ran, made) = (Cell::new(0u32), Cell::new(0u32));
    let r = runner.run(&section_in(m, bvh), |s| {
        ran.set(ran.get() + 1);
        if check(m, s)? {
            made.set(made.get() + 1);
        }
        Ok(())
    });
    if let Err(e) = r {
        panic!("{}: {e}", models()[k].0);
    }
    (ran.get(), made.get())
}

fn assert_most_cut(what: &str, ran: u32, made: u32, at_least: u32) {
    eprintln!("{what}: {made} of {ran} random sections gave parts");
    assert!(ran >= at_least, "{what}: only {ran} cases ran");
    assert!(
        made as f64 >= 0.8 * ran as f64,
        "{what}: only {made} of {ran} sections gave parts"
    );
}

#[test]
fn random_exact_cuts_conserve_volume_and_close() {
    let tol = Tolerances::default();
    let check = |m: &Mesh, s: Section| -> Result<bool, TestCaseError> {
        let Ok(con) = contour::compute(m, &s, &tol) else {
            return Ok(false);
        };
        let Ok(r) = con.pick_region(&s) else {
            return Ok(false);
        };
        let Ok(p) = exact_cut(m, &con, r) else {
            return Ok(false);
        };
        let v = m.signed_volume();
        let (v1, v2) = (p.m1.signed_volume(), p.m2.signed_volume());
        prop_assert!(rel(v1 + v2, v) < 1e-9, "{} + {} vs {}", v1, v2, v);
        prop_assert!(v1 > 0.0 && v2 > 0.0);
        for part in [&p.m1, &p.m2] {
            let rep = MeshReport::of(part, false, &tol);
            prop_assert!(rep.is_closed_manifold(), "{:?}", rep);
        }
        Ok(true)
    };
    let mut total = (0, 0);
    for k in 0..models().len() {
        let (ran, made) = count(k, 350, check);
        assert_most_cut(models()[k].0, ran, made, 350);
        total = (total.0 + ran, total.1 + made);
    }
    assert!(total.0 >= 1000, "{} sections in all", total.0);
}

#[test]
fn random_threaded_cuts_never_panic_and_close() {
    let tol = Tolerances::default();
    let check = |m: &Mesh, s: Section| -> Result<bool, TestCaseError> {
        let Ok(o) = run_cut(m, &CutParams::new(s), &tol, &ManifoldEngine::default()) else {
            return Ok(false);
        };
        prop_assert!(
            rel(
                o.split[0].signed_volume() + o.split[1].signed_volume(),
                m.signed_volume()
            ) < 1e-9
        );
        for part in [&o.m1, &o.m2] {
            let rep = MeshReport::of(part, false, &tol);
            prop_assert!(rep.is_closed_manifold(), "{:?}", rep);
            prop_assert!(rep.signed_volume_mm3 > 0.0);
        }
        Ok(true)
    };
    let (ran, made) = count(0, 16, check);
    assert_most_cut("bear, threaded", ran, made, 16);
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
