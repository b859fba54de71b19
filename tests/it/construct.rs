//! The connector by construction: it matches the Boolean it replaces (volume, closed
//! parts) over random sections, leaves every triangle off the cut face bit-identical, and
//! the exact wall proof catches a thin feature the sampled rays it replaced missed.

use std::cell::Cell;

use glam::DVec3;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use screwsplit_core::boolean::ManifoldEngine;
use screwsplit_core::collision::CollisionMethod;
use screwsplit_core::connector::{
    self, BuiltBy, Connected, ConnectorKind, ConnectorSpec, Detail, BASE_OVERLAP_MM,
};
use screwsplit_core::contour::Section;
use screwsplit_core::geom::PlaneFrame;
use screwsplit_core::mesh::bvh::Bvh;
use screwsplit_core::mesh::report::MeshReport;
use screwsplit_core::pipeline::{run_cut, CutOutput, CutParams};
use screwsplit_core::tolerance::Tolerances;
use screwsplit_core::Mesh;

use crate::support::*;

/// An axis-aligned box, outward (or inward, for a cavity).
fn cuboid(min: DVec3, max: DVec3, outward: bool) -> Mesh {
    let c = |i: usize| {
        DVec3::new(
            if i & 1 == 0 { min.x } else { max.x },
            if i & 2 == 0 { min.y } else { max.y },
            if i & 4 == 0 { min.z } else { max.z },
        )
    };
    let positions = (0..8).map(c).collect();
    let mut triangles = vec![
        [0, 2, 3],
        [0, 3, 1],
        [4, 5, 7],
        [4, 7, 6],
        [0, 1, 5],
        [0, 5, 4],
        [2, 6, 7],
        [2, 7, 3],
        [0, 4, 6],
        [0, 6, 2],
        [1, 3, 7],
        [1, 7, 5],
    ];
    if !outward {
        triangles
            .iter_mut()
            .for_each(|t: &mut [u32; 3]| t.swap(1, 2));
    }
    Mesh::new(positions, triangles)
}

/// The connector of cut `o` (made with `p`) built again on its split pieces, `how`, at
/// `detail`.
fn rebuild(
    o: &CutOutput,
    p: &CutParams,
    how: BuiltBy,
    detail: Detail,
) -> screwsplit_core::Result<Connected> {
    let i = &o.info;
    connector::build_by(
        &o.split[0],
        &o.split[1],
        i.center_mm,
        i.normal,
        i.r_inscribed_mm,
        &p.connector,
        &ManifoldEngine::default(),
        how,
        detail,
    )
}

fn joined(a: Mesh, b: &Mesh) -> Mesh {
    let mut m = a;
    let off = m.positions.len() as u32;
    m.positions.extend_from_slice(&b.positions);
    m.triangles
        .extend(b.triangles.iter().map(|t| t.map(|v| v + off)));
    m
}

/// The wall check this replaced: 16 points on a ring every 0.5 mm must be inside.
fn sampled_free_depth(m: &Mesh, origin: DVec3, dir: DVec3, radius: f64, max: f64) -> f64 {
    let bvh = Bvh::build(m);
    let frame = PlaneFrame::new(origin, dir);
    let mut ok = 0.0;
    let mut z: f64 = 0.5;
    while z <= max + 1e-9 {
        let c = origin + dir * z;
        let inside = bvh.contains(m, c)
            && (0..16).all(|i| {
                let th = std::f64::consts::TAU * i as f64 / 16.0;
                bvh.contains(m, c + (frame.u * th.cos() + frame.v * th.sin()) * radius)
            });
        if !inside {
            break;
        }
        ok = z;
        z += 0.5;
    }
    ok
}

#[test]
fn a_thin_slot_between_the_sampled_rays_shrinks_the_bolt() {
    // The remainder: a 60 mm block above the cut face z = 0, with a 0.2 mm slot inside it
    // reaching to 0.2 mm from where an M24 hole's wall would be, at 11.25° — halfway
    // between two of the old check's 16 rays. The cut-off piece below.
    let (origin, normal) = (DVec3::ZERO, -DVec3::Z);
    let dir = -normal;
    let frame = PlaneFrame::new(origin, dir);
    let th = 11.25f64.to_radians();
    let w = frame.u * th.cos() + frame.v * th.sin();
    let across = dir.cross(w);
    // The slot as a box in its own frame (w, across, dir), turned into place.
    let mut slot = cuboid(
        DVec3::new(12.5, -0.1, 5.0),
        DVec3::new(20.0, 0.1, 15.0),
        false,
    );
    for p in &mut slot.positions {
        *p = w * p.x + across * p.y + dir * p.z;
    }
    let m2 = joined(
        cuboid(DVec3::new(-30., -30., 0.), DVec3::new(30., 30., 60.), true),
        &slot,
    );
    let m1 = cuboid(DVec3::new(-30., -30., -20.), DVec3::new(30., 30., 0.), true);
    let rep = MeshReport::of(&m2, true, &Tolerances::default());
    assert!(
        rep.is_closed_manifold() && rep.self_intersecting_pairs == 0,
        "{rep:?}"
    );
    // R = 19 mm gives an M24 (k = 2/3): hole radius 12.3, wall to 13.5 mm.
    let spec = ConnectorSpec::default();
    let r_check = 12.0 + spec.clearance_mm + spec.min_wall_mm;
    let deep = sampled_free_depth(&m2, origin, dir, r_check, 50.0);
    assert_eq!(deep, 50.0, "the sampled check sees the slot");
    let c = connector::build(
        &m1,
        &m2,
        origin,
        normal,
        19.0,
        &spec,
        &ManifoldEngine::default(),
    )
    .unwrap();
    assert_eq!(c.report.kind, ConnectorKind::Bolt);
    assert!(c.report.nominal_diameter_mm < 24.0, "{:?}", c.report);
    assert!(
        c.report
            .warnings
            .iter()
            .any(|w| w.contains("M24 did not fit")),
        "{:?}",
        c.report.warnings
    );
    assert_eq!(c.report.built_by, BuiltBy::Construction, "{:?}", c.report);
    // Without the slot the M24 fits.
    let plain = cuboid(DVec3::new(-30., -30., 0.), DVec3::new(30., 30., 60.), true);
    let c = connector::build(
        &m1,
        &plain,
        origin,
        normal,
        19.0,
        &spec,
        &ManifoldEngine::default(),
    )
    .unwrap();
    assert_eq!(c.report.nominal_diameter_mm, 24.0, "{:?}", c.report);
    for part in [&c.m1, &c.m2] {
        assert_solid(part, "block with an M24");
    }
}

#[test]
fn the_constructed_connector_keeps_every_triangle_off_the_cut_face() {
    let m = demo_300();
    let tol = Tolerances::default();
    let mut p = CutParams::new(Section::parse("85,45,5,1,0,0").unwrap());
    p.collision = CollisionMethod::Off;
    let o = run_cut(&m, &p, &tol, &ManifoldEngine::default()).unwrap();
    assert_eq!(o.info.connector.built_by, BuiltBy::Construction);
    let plane = PlaneFrame::new(o.info.center_mm, o.info.normal);
    for (before, after) in [(&o.split[0], &o.m1), (&o.split[1], &o.m2)] {
        let key =
            |m: &Mesh, t: [u32; 3]| t.map(|v| m.positions[v as usize].to_array().map(f64::to_bits));
        let kept: std::collections::HashSet<_> =
            after.triangles.iter().map(|&t| key(after, t)).collect();
        // How many of `tris` there are, each asserted kept as it was.
        let all_kept = |tris: Vec<[u32; 3]>, what: &str| {
            for &t in &tris {
                assert!(kept.contains(&key(before, t)), "{what} changed");
            }
            tris.len()
        };
        let on_face = |t: &[u32; 3]| {
            t.iter()
                .all(|&v| plane.height(before.positions[v as usize]).abs() < 1e-6)
        };
        let off_face = before.triangles.iter().filter(|t| !on_face(t)).copied();
        assert!(all_kept(off_face.collect(), "a triangle off the face") > 1000);
        // On the face, only the triangles near the footprint are made anew: one whose
        // box in the plane lies beyond the connector's square is kept as it was.
        let reach = o.info.connector.nominal_diameter_mm + 2.0;
        let far = before.triangles.iter().filter(|&&t| {
            let q = t.map(|v| plane.to_2d(before.positions[v as usize]));
            on_face(&t)
                && (q.iter().all(|p| p.x > reach)
                    || q.iter().all(|p| p.x < -reach)
                    || q.iter().all(|p| p.y > reach)
                    || q.iter().all(|p| p.y < -reach))
        });
        let n_far = all_kept(
            far.copied().collect(),
            "a face triangle far from the connector",
        );
        assert!(
            n_far >= 3,
            "{n_far} face triangles lie beyond the connector"
        );
        assert_solid(after, "constructed part");
    }
}

/// The one pass over a part (`construct::scan`) answers the wall proof's questions as a
/// fresh pass over every triangle does: its triangles near the box it was made for, and
/// for any cylinder (inside that box: filtered from them; beyond it: gathered afresh).
#[test]
fn the_part_scan_gathers_what_a_full_pass_gathers() {
    use screwsplit_core::construct;
    use screwsplit_core::wall::{self, Cylinder};
    let m = demo_300();
    let tol = Tolerances::default();
    let mut p = CutParams::new(Section::parse("85,45,5,1,0,0").unwrap());
    p.collision = CollisionMethod::Off;
    let o = run_cut(&m, &p, &tol, &ManifoldEngine::default()).unwrap();
    let (c, n) = (o.info.center_mm, o.info.normal);
    let cyl = |dir: DVec3, radius_mm: f64, height_mm: f64| Cylinder {
        origin: c,
        dir,
        radius_mm,
        height_mm,
    };
    for (part, dir) in [(&o.split[0], -n), (&o.split[1], n)] {
        let reach = cyl(dir, 12.0, 30.0);
        let scanned = construct::scan(part, c, -dir, 1e-6, reach.bounds());
        let full = wall::candidates(part, &reach);
        assert!(
            full.len() > 20 && full.len() < part.triangles.len() / 2,
            "the reach holds some triangles, not most ({} of {})",
            full.len(),
            part.triangles.len()
        );
        assert_eq!(scanned.near(), &full[..]);
        for q in [
            cyl(dir, 6.0, 10.0),
            cyl(dir, 12.0, 30.0),
            cyl(-dir, 6.0, 10.0),
            cyl(dir, 20.0, 60.0),
        ] {
            assert_eq!(scanned.candidates(part, &q), wall::candidates(part, &q));
        }
    }
}

/// Random sections over three models: the constructed connector and the Boolean one it
/// replaces give the same volumes (to 1e-6) and closed parts.
#[test]
fn constructed_connectors_match_the_boolean_ones() {
    let tol = Tolerances::default();
    let engine = ManifoldEngine::default();
    let mut total = (0u32, 0u32);
    for name in ["bear", "triceratops_cgal_5660t.stl", "dino_cgal_7828t.stl"] {
        let m = load_300(name, false).0;
        let bvh = Bvh::build(&m);
        let b = m.bbox();
        let strategy = (
            (b.min.x..b.max.x, b.min.y..b.max.y, b.min.z..b.max.z),
            (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64),
            prop_oneof![
                Just(ConnectorKind::Bolt),
                Just(ConnectorKind::Stud),
                Just(ConnectorKind::Dowel)
            ],
        )
            .prop_filter_map("a centre inside the model", |(c, n, k)| {
                let c = DVec3::new(c.0, c.1, c.2);
                if !bvh.contains(&m, c) {
                    return None;
                }
                Section::new(c, DVec3::new(n.0, n.1, n.2), 40.0)
                    .ok()
                    .map(|s| (s, k))
            });
        let mut runner = TestRunner::new(Config {
            cases: 80,
            failure_persistence: None,
            max_global_rejects: 5000,
            ..Config::default()
        });
        let (ran, built) = (Cell::new(0u32), Cell::new(0u32));
        let r = runner.run(&strategy, |(s, kind)| {
            let mut p = CutParams::new(s);
            p.collision = CollisionMethod::Off;
            p.connector.kind = kind;
            let Ok(o) = run_cut(&m, &p, &tol, &engine) else {
                return Ok(());
            };
            ran.set(ran.get() + 1);
            let i = &o.info;
            let reference = rebuild(&o, &p, BuiltBy::Boolean, Detail::Print)
                .map_err(|e| TestCaseError::fail(format!("boolean: {e}")))?;
            prop_assert_eq!(
                &reference.report.nominal_diameter_mm,
                &i.connector.nominal_diameter_mm
            );
            if i.connector.built_by == BuiltBy::Construction {
                built.set(built.get() + 1);
            }
            for (made, want, what) in [(&o.m1, &reference.m1, "m1"), (&o.m2, &reference.m2, "m2")] {
                let rep = MeshReport::of(made, false, &tol);
                prop_assert!(rep.is_closed_manifold(), "{} {}: {:?}", name, what, rep);
                let (a, b) = (made.signed_volume(), want.signed_volume());
                prop_assert!(
                    rel(a, b) < 1e-6,
                    "{} {} {:?}: {} vs {} by Boolean",
                    name,
                    what,
                    kind,
                    a,
                    b
                );
            }
            Ok(())
        });
        if let Err(e) = r {
            panic!("{name}: {e}");
        }
        eprintln!(
            "{name}: {} of {} connectors by construction",
            built.get(),
            ran.get()
        );
        total = (total.0 + ran.get(), total.1 + built.get());
    }
    assert!(total.0 >= 200, "only {} sections cut", total.0);
    assert!(total.1 as f64 >= 0.9 * total.0 as f64, "{total:?}");
}

/// A bolt on a thin tip of the bear (the tip stands only 1.6 mm above its cut face): the
/// Boolean join reaches behind the face only as deep as half the room the tip leaves,
/// so its base never pokes out through the tip (it did with the fixed 1 mm reach: a
/// 0.12 mm³ nub, found by the property test above), and it agrees with the construction.
#[test]
fn the_boolean_bolt_on_a_thin_tip_does_not_poke_through_it() {
    let tol = Tolerances::default();
    let engine = ManifoldEngine::default();
    let m = demo_300();
    let s = Section::new(
        DVec3::new(-112.38654858030986, -103.17220923316118, 39.71027781308258),
        DVec3::new(-0.5642911987598109, -0.7152056890886364, 0.4123787886124411),
        40.0,
    )
    .expect("section");
    let mut p = CutParams::new(s);
    p.collision = CollisionMethod::Off;
    p.connector.kind = ConnectorKind::Bolt;
    let o = run_cut(&m, &p, &tol, &engine).expect("cut");
    let i = &o.info;
    let tip = &o.split[0];
    let height = |q: DVec3| (q - i.center_mm).dot(i.normal);
    let top = tip
        .positions
        .iter()
        .map(|&q| height(q))
        .fold(f64::MIN, f64::max);
    assert!(
        top < BASE_OVERLAP_MM * 2.0,
        "the tip stands {top} mm: not thin"
    );
    let boolean = rebuild(&o, &p, BuiltBy::Boolean, Detail::Print).expect("boolean");
    assert_solid(&boolean.m1, "the tip with its bolt, by Booleans");
    let bvh = Bvh::build(tip);
    let poking: Vec<DVec3> = boolean
        .m1
        .positions
        .iter()
        .copied()
        .filter(|&q| {
            height(q) > 1e-6
                && !bvh.contains(tip, q)
                && bvh
                    .closest_point(tip, q, 1.0)
                    .is_none_or(|c| c.distance_mm > 1e-6)
        })
        .collect();
    assert!(
        poking.is_empty(),
        "the bolt's base pokes out of the tip at {poking:?}"
    );
    let (a, b) = (o.m1.signed_volume(), boolean.m1.signed_volume());
    assert_eq!(i.connector.built_by, BuiltBy::Construction);
    assert!(
        rel(a, b) < 1e-9,
        "{a} by construction vs {b} mm³ by Booleans"
    );
}

/// The planner's draft connector (`Detail::Draft`): closed parts with a fraction of the
/// printed thread's triangles, never smaller where solid than the printed parts (its bolt
/// contains the printed bolt, its hole lies inside the printed hole), so a draft fit or
/// screwing check is never more lenient than the printed one.
#[test]
fn the_draft_connector_contains_the_printed_bolt_and_lies_inside_its_hole() {
    let m = demo_300();
    let tol = Tolerances::default();
    let engine = ManifoldEngine::default();
    for kind in [
        ConnectorKind::Bolt,
        ConnectorKind::Dowel,
        ConnectorKind::Stud,
    ] {
        let mut p = CutParams::new(Section::parse("85,45,5,1,0,0").unwrap());
        p.collision = CollisionMethod::Off;
        p.connector.kind = kind;
        let o = run_cut(&m, &p, &tol, &engine).unwrap();
        let build = |detail| rebuild(&o, &p, BuiltBy::Construction, detail).expect("connector");
        let print = build(Detail::Print);
        let draft = build(Detail::Draft);
        assert_eq!(draft.report.kind, print.report.kind, "{kind:?}");
        assert_eq!(draft.report.length_mm, print.report.length_mm, "{kind:?}");
        for (d, pr, what) in [(&draft.m1, &print.m1, "m1"), (&draft.m2, &print.m2, "m2")] {
            assert_solid(d, &format!("{kind:?} draft {what}"));
            let (vd, vp) = (d.signed_volume(), pr.signed_volume());
            // Bolt (or pin) grows, hole shrinks: the draft part holds more material.
            assert!(
                vd >= vp - 1e-9 * vp,
                "{kind:?} {what}: draft {vd} < print {vp}"
            );
            // Not much more: the bolt's thread depth, on a 46 cm³ arm.
            assert!(vd < vp * 1.05, "{kind:?} {what}: draft {vd} ≫ print {vp}");
        }
        let added = |c: &connector::Connected| {
            c.m1.triangles.len() + c.m2.triangles.len()
                - o.split[0].triangles.len()
                - o.split[1].triangles.len()
        };
        // A thread's helix is most of its triangles; a dowel is plain cylinders either way.
        let fewer = if kind == ConnectorKind::Dowel { 2 } else { 10 };
        assert!(
            fewer * added(&draft) < added(&print),
            "{kind:?}: draft adds {} triangles, print {}",
            added(&draft),
            added(&print)
        );
        if let (Some(sd), Some(sp)) = (&draft.stud, &print.stud) {
            assert_solid(sd, "draft stud");
            assert!(sd.signed_volume() >= sp.signed_volume());
            let (bd, bp) = (sd.bbox(), sp.bbox());
            assert!(bd.min.cmple(bp.min + 1e-9).all() && bd.max.cmpge(bp.max - 1e-9).all());
        }
    }
}
