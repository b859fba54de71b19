//! The self-intersection repair of only the neighbourhood (`repair::local`): the same solid
//! as the whole-mesh rebuild, every triangle away from the pairs kept bit-identical.

use std::collections::HashSet;

use glam::DVec3;
use proptest::prelude::*;
use screwsplit_core::boolean;
use screwsplit_core::mesh::bvh::Bvh;
use screwsplit_core::mesh::io;
use screwsplit_core::mesh::report::{MeshReport, SELF_X_LIMIT};
use screwsplit_core::repair::{self, clean, local, Fix, RepairOptions};
use screwsplit_core::tolerance::Tolerances;
use screwsplit_core::Mesh;

use crate::support::{assert_solid, data, demo_300, rel};

/// A ball of `8·4^level` triangles, centre `c`, radius `r` mm.
fn ball(level: usize, c: DVec3, r: f64) -> Mesh {
    let positions = vec![
        DVec3::X,
        DVec3::Y,
        DVec3::Z,
        -DVec3::X,
        -DVec3::Y,
        -DVec3::Z,
    ];
    let triangles = vec![
        [0, 1, 2],
        [1, 3, 2],
        [3, 4, 2],
        [4, 0, 2],
        [1, 0, 5],
        [3, 1, 5],
        [4, 3, 5],
        [0, 4, 5],
    ];
    let mut m = Mesh::new(positions, triangles);
    for _ in 0..level {
        m = m.subdivided();
    }
    for p in &mut m.positions {
        *p = c + p.normalize() * r;
    }
    m
}

/// A cube of side `side` mm centred at the origin, every face split in four `level` times.
fn cube(side: f64, level: usize) -> Mesh {
    let h = side / 2.0;
    let positions = (0..8)
        .map(|i| {
            DVec3::new(
                if i & 1 == 0 { -h } else { h },
                if i & 2 == 0 { -h } else { h },
                if i & 4 == 0 { -h } else { h },
            )
        })
        .collect();
    let triangles = vec![
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ];
    let mut m = Mesh::new(positions, triangles);
    for _ in 0..level {
        m = m.subdivided();
    }
    m
}

/// A triangle by its corners' bit patterns, rotated to start at the smallest.
fn key(m: &Mesh, t: usize) -> [[u64; 3]; 3] {
    let c = m
        .corners(t)
        .map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()]);
    let k = (0..3).min_by_key(|&k| c[k]).unwrap_or(0);
    [c[k], c[(k + 1) % 3], c[(k + 2) % 3]]
}

/// Resolves `m` locally and checks it against the whole-mesh rebuild: a clean solid of the
/// same volume (1e-9) and genus, and every input triangle wholly outside the slabs still
/// there, bit for bit. Returns the local result.
fn check_against_whole(m: &Mesh, what: &str) -> local::LocalRebuild {
    let tol = Tolerances::default();
    let pairs = Bvh::self_intersections(m, SELF_X_LIMIT);
    assert!(!pairs.is_empty() && pairs.len() < SELF_X_LIMIT, "{what}");
    let l = local::resolve_locally(m, &pairs)
        .expect("local rebuild")
        .unwrap_or_else(|| panic!("{what}: the local rebuild did not apply"));
    let whole = boolean::resolve_self_intersections(m).expect("whole rebuild");
    assert_solid(&l.mesh, what);
    let (a, b) = (l.mesh.signed_volume(), whole.signed_volume());
    assert!(rel(a, b) < 1e-9, "{what}: local {a} mm³, whole {b} mm³");
    let (ra, rb) = (
        MeshReport::of(&l.mesh, false, &tol),
        MeshReport::of(&whole, false, &tol),
    );
    assert_eq!(ra.genus, rb.genus, "{what}");
    assert_eq!(ra.components, rb.components, "{what}");
    // Away from the slabs nothing moved.
    let out: HashSet<_> = (0..l.mesh.triangles.len())
        .map(|t| key(&l.mesh, t))
        .collect();
    let mut outside = 0;
    for t in 0..m.triangles.len() {
        let c = m.corners(t);
        let away = l.slabs.iter().all(|s| {
            let k = s.axis;
            s.misses(
                c[0][k].min(c[1][k]).min(c[2][k]),
                c[0][k].max(c[1][k]).max(c[2][k]),
            )
        });
        if away {
            outside += 1;
            assert!(out.contains(&key(m, t)), "{what}: triangle {t} changed");
        }
    }
    assert!(
        outside + l.rebuilt_triangles >= m.triangles.len() * 9 / 10,
        "{what}: {outside} outside, {} rebuilt of {}",
        l.rebuilt_triangles,
        m.triangles.len()
    );
    l
}

#[test]
fn the_broken_models_are_rebuilt_in_a_slab_to_the_whole_rebuilds_solid() {
    let tol = Tolerances::default();
    for (f, at_most) in [
        ("bull_cgal_12396t.stl", 0.05),
        ("camel_cgal_19536t.stl", 0.05),
    ] {
        let m = clean::clean(&io::load(&data(f)).expect("load"), &tol).0;
        let l = check_against_whole(&m, f);
        let share = l.rebuilt_triangles as f64 / m.triangles.len() as f64;
        assert!(share <= at_most, "{f}: rebuilt {share:.3} of the mesh");
        // The repair step takes this path and says how much it rebuilt.
        let opts = RepairOptions {
            repair: true,
            solidify_voxels: None,
        };
        let (fixed, report) = repair::repair(&m, opts, &tol).expect("repair");
        assert_solid(&fixed, f);
        let fix = report
            .fixes
            .iter()
            .find(|x| matches!(x, Fix::ResolvedSelfIntersections { .. }))
            .unwrap_or_else(|| panic!("{f}: {report}"));
        let Fix::ResolvedSelfIntersections {
            rebuilt_triangles,
            of_triangles,
            ..
        } = fix
        else {
            unreachable!()
        };
        assert_eq!(*rebuilt_triangles, l.rebuilt_triangles, "{f}");
        assert_eq!(*of_triangles, m.triangles.len(), "{f}");
        let text = fix.to_string();
        assert!(
            text.contains(&format!(
                "rebuilt {} of {} triangles around them",
                l.rebuilt_triangles,
                m.triangles.len()
            )),
            "{text}"
        );
    }
}

#[test]
fn pairs_spread_over_the_model_rebuild_the_whole_mesh_and_say_so() {
    // The low-poly panda's 50 pairs lie across the model with 100 mm triangles: slabs
    // around them would hold most of it.
    let tol = Tolerances::default();
    let m = clean::clean(
        &io::load(&data("panda_lowpoly_panda3d_1798t.stl")).expect("load"),
        &tol,
    )
    .0;
    let pairs = Bvh::self_intersections(&m, SELF_X_LIMIT);
    assert!(local::resolve_locally(&m, &pairs).expect("local").is_none());
    let opts = RepairOptions {
        repair: true,
        solidify_voxels: None,
    };
    let (_, report) = repair::repair(&m, opts, &tol).expect("repair");
    let text = report.to_string();
    assert!(text.contains("(rebuilt the whole mesh)"), "{text}");
}

#[test]
fn a_ball_sunk_into_the_bear_widens_the_slab_over_its_inner_part() {
    // The ball's inner part lies inside the bear, bounded by the intersection ring: a slab
    // around the intersecting pairs (their span plus a margin of their longest edge)
    // would cut through it (a section of winding number 2 there), so the slab must widen
    // until it holds all of it.
    // A 100 mm cube of 3 mm triangles; a ball of radius 25 mm, its centre 20 mm below the
    // top face: the ring (radius 15 mm) is 10 mm inside the ball's widest circle, which
    // lies inside the cube, and the inner part reaches 45 mm down.
    let mut m = cube(100.0, 5);
    let b = ball(4, DVec3::new(0.0, 0.0, 30.0), 25.0);
    let first_ball_vertex = m.positions.len();
    m.append(&b);
    let pairs = Bvh::self_intersections(&m, SELF_X_LIMIT);
    assert!(m.signed_volume() > 0.0);
    let l = check_against_whole(&m, "cube + ball");
    assert_eq!(l.slabs.len(), 1);
    let (axis, lo, hi) = (l.slabs[0].axis, l.slabs[0].lo_mm, l.slabs[0].hi_mm);
    // The span of the pairs along the slab's axis, and the margin.
    let (mut pmin, mut pmax, mut margin) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
    for &t in pairs.iter().flat_map(|(a, b)| [a, b]) {
        let c = m.corners(t);
        for k in 0..3 {
            pmin = pmin.min(c[k][axis]);
            pmax = pmax.max(c[k][axis]);
            margin = margin.max((c[k] - c[(k + 1) % 3]).length());
        }
    }
    // The ball's inner part: its vertices the rebuild removed.
    let kept: HashSet<[u64; 3]> = l
        .mesh
        .positions
        .iter()
        .map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
        .collect();
    let inner: Vec<f64> = m.positions[first_ball_vertex..]
        .iter()
        .filter(|p| !kept.contains(&[p.x.to_bits(), p.y.to_bits(), p.z.to_bits()]))
        .map(|p| p[axis])
        .collect();
    let (imin, imax) = inner
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    assert!(!inner.is_empty());
    assert!(
        imin < pmin - margin || imax > pmax + margin,
        "the inner part [{imin}, {imax}] lies within the pairs' slab [{}, {}]: the case does not test widening",
        pmin - margin,
        pmax + margin
    );
    assert!(
        lo.is_none_or(|a| a < imin),
        "lower plane {lo:?}, inner part from {imin}"
    );
    assert!(
        hi.is_none_or(|b| b > imax),
        "upper plane {hi:?}, inner part to {imax}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]

    /// Balls of random size sunk to random depths at random places on the bear: the local
    /// rebuild gives the whole rebuild's solid and keeps the rest bit-identical.
    #[test]
    fn a_ball_anywhere_on_the_bear_rebuilds_locally_to_the_whole_rebuilds_solid(
        at in 0usize..27_000,
        r in 2.0f64..12.0,
        depth in -0.6f64..0.6,
    ) {
        let mut m = demo_300();
        let v = (at * 7919) % m.positions.len();
        let p = m.positions[v];
        // Outward normal at the vertex: the area-weighted normals of its faces.
        let mut n = DVec3::ZERO;
        for t in &m.triangles {
            if t.contains(&(v as u32)) {
                let [a, b, c] = t.map(|i| m.positions[i as usize]);
                n += (b - a).cross(c - a);
            }
        }
        let n = n.normalize_or_zero();
        prop_assume!(n != DVec3::ZERO);
        m.append(&ball(2, p + n * (depth * r), r));
        let pairs = Bvh::self_intersections(&m, SELF_X_LIMIT);
        prop_assume!(!pairs.is_empty() && pairs.len() < SELF_X_LIMIT);
        check_against_whole(&m, &format!("ball r {r:.2} at vertex {v}, depth {depth:.2}"));
    }
}

/// The report `repair_reporting` hands back (scanned near what changed) is the whole scan's.
#[test]
fn the_repairs_report_of_its_result_is_a_whole_scans() {
    let tol = Tolerances::default();
    for f in ["bull_cgal_12396t.stl", "camel_cgal_19536t.stl"] {
        let m = io::load(&data(f)).expect("load");
        let opts = RepairOptions {
            repair: true,
            solidify_voxels: None,
        };
        let r = repair::repair_reporting(&m, opts, &tol).expect("repair");
        assert_eq!(r.as_given, MeshReport::of(&m, true, &tol), "{f}: as given");
        assert_eq!(
            r.report,
            MeshReport::of(&r.mesh, true, &tol),
            "{f}: repaired"
        );
        assert!(r.as_given.self_intersecting_pairs > 0, "{f}");
        assert_eq!(r.report.self_intersecting_pairs, 0, "{f}");
    }
}

/// `mesh` with the vertices within `r` mm of `at` pushed by `d` mm (fully at `at`, fading to
/// nothing at `r`), its triangles in reverse order and, with `dup`, the first triangle near
/// `at` doubled.
fn dented(mesh: &Mesh, at: DVec3, r: f64, d: DVec3, dup: bool) -> Mesh {
    let mut m = mesh.clone();
    for p in &mut m.positions {
        let s = (*p - at).length();
        if s < r {
            *p += d * (1.0 - s / r);
        }
    }
    m.triangles.reverse();
    if dup {
        let near = m
            .triangles
            .iter()
            .position(|t| (m.positions[t[0] as usize] - at).length() < r);
        if let Some(t) = near {
            let tri = m.triangles[t];
            m.triangles.push(tri);
        }
    }
    m
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 16, ..ProptestConfig::default() })]

    /// The bear with two balls sunk into it, then one ball moved to sink in elsewhere, and a
    /// dent of random size and depth pressed in at a third place, the triangles in another
    /// order and some with a triangle doubled: the scan of only what changed finds exactly
    /// the whole scan's pairs (old with old, new with old, new with new).
    #[test]
    fn the_scan_of_what_changed_finds_the_whole_scans_pairs(
        at in 0usize..27_000,
        r in 3.0f64..30.0,
        push in -12.0f64..12.0,
        dup in any::<bool>(),
    ) {
        let bear = demo_300();
        let n = bear.positions.len();
        let vertex = |k: usize| bear.positions[(at * 7919 + k * n / 5) % n];
        let centre = bear.bbox().center();
        let sunk = |p: DVec3| ball(2, p - (p - centre).normalize_or_zero() * 4.0, 8.0);
        // A ball that stays (its pairs are old ones) and one that moves.
        let mut bear = bear.clone();
        bear.append(&ball(2, centre + (vertex(0) - centre) * 1.02, 6.0));
        let mut before = bear.clone();
        before.append(&sunk(vertex(4)));
        let before_pairs = Bvh::self_intersections(&before, usize::MAX);
        let mut moved = bear.clone();
        moved.append(&sunk(vertex(1)));
        let p = vertex(2);
        let after = dented(&moved, p, r, (p - centre).normalize_or_zero() * push, dup);
        let whole = Bvh::self_intersections(&after, usize::MAX);
        prop_assume!(!before_pairs.is_empty() && !whole.is_empty());
        let local = Bvh::self_intersections_after_change(&before, &before_pairs, &after, None, usize::MAX);
        prop_assert_eq!(&local, &whole, "dent r {:.1} push {:.1} at {}", r, push, p);
    }
}

/// Puts a zero-area cap into `m` on the edge from corner `k` of triangle `f`: a new vertex
/// at the edge's middle splits `f`, and the cap closes the T-junction against the
/// triangle across the edge. Nothing where that triangle is not there.
fn insert_cap(m: &mut Mesh, f: usize, k: usize) {
    let t = m.triangles[f];
    let (a, b, x) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
    let across = |s: &[u32; 3]| (0..3).any(|j| s[j] == b && s[(j + 1) % 3] == a);
    if !m.triangles.iter().any(across) {
        return;
    }
    let c = m.positions.len() as u32;
    let middle = 0.5 * (m.positions[a as usize] + m.positions[b as usize]);
    m.positions.push(middle);
    m.triangles[f] = [a, c, x];
    m.triangles.push([c, b, x]);
    m.triangles.push([a, b, c]);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 16, ..ProptestConfig::default() })]

    /// The bear with a ball sunk into it, spoiled at and near the intersecting triangles as
    /// exports spoil meshes (triangles doubled, corners twinned a nanometre off, zero-area
    /// caps in T-junctions): the scan of what `clean_traced` changed, from its origins,
    /// finds exactly the whole scan's pairs of the cleaned mesh, as matching the triangles
    /// by their corners does.
    #[test]
    fn the_scan_after_a_traced_clean_finds_the_whole_scans_pairs(
        at in 0usize..27_000,
        spoils in prop::collection::vec((0u8..3, 0usize..10_000), 1..24),
    ) {
        let tol = Tolerances::default();
        let mut m = demo_300();
        let n = m.positions.len();
        let p = m.positions[(at * 7919) % n];
        let centre = m.bbox().center();
        m.append(&ball(2, p - (p - centre).normalize_or_zero() * 4.0, 8.0));
        let pairs = Bvh::self_intersections(&m, usize::MAX);
        prop_assume!(!pairs.is_empty());
        for &(kind, i) in &spoils {
            let (x, y) = pairs[i % pairs.len()];
            let f = if i % 2 == 0 { x } else { y };
            match kind {
                0 => {
                    let t = m.triangles[f];
                    m.triangles.push(t);
                }
                1 => {
                    let v = m.triangles[f][i % 3];
                    m.positions.push(m.positions[v as usize] + DVec3::new(1e-9, 0.0, -1e-9));
                    m.triangles[f][i % 3] = (m.positions.len() - 1) as u32;
                }
                _ => insert_cap(&mut m, f, i % 3),
            }
        }
        let before_pairs = Bvh::self_intersections(&m, usize::MAX);
        let c = clean::clean_traced(&m, &tol);
        prop_assert!(!c.report.is_empty());
        prop_assert_eq!(c.origin.len(), c.mesh.triangles.len());
        let whole = Bvh::self_intersections(&c.mesh, usize::MAX);
        let traced = Bvh::self_intersections_after_change(
            &m,
            &before_pairs,
            &c.mesh,
            Some(&c.origin),
            usize::MAX,
        );
        prop_assert_eq!(&traced, &whole, "spoils {:?}", spoils);
        let by_corners =
            Bvh::self_intersections_after_change(&m, &before_pairs, &c.mesh, None, usize::MAX);
        prop_assert_eq!(&by_corners, &whole);
    }
}
