//! The fit-test coupon: every part closed, one bolt and one hole per clearance marked by
//! its number of notches, and a section through each pair, assembled, measures the
//! clearance it states; `screwsplit coupon` writes it and checks its arguments.

use glam::DVec3;
use screwsplit_core::coupon::{self, CouponRole, CouponSpec, NOTCH_MM, PLATE_MM};
use screwsplit_core::mesh::Mesh;

use crate::cli::{cli, tmp};
use crate::support::assert_solid;

/// Distances from `from` along `dir` at which the ray crosses `m` (Möller–Trumbore).
fn crossings(m: &Mesh, from: DVec3, dir: DVec3) -> Vec<f64> {
    let mut out = Vec::new();
    for t in &m.triangles {
        let [a, b, c] = t.map(|i| m.positions[i as usize]);
        let (e1, e2) = (b - a, c - a);
        let p = dir.cross(e2);
        let det = e1.dot(p);
        if det.abs() < 1e-14 {
            continue;
        }
        let s = from - a;
        let u = s.dot(p) / det;
        let q = s.cross(e1);
        let v = dir.dot(q) / det;
        if !(0.0..=1.0).contains(&u) || v < 0.0 || u + v > 1.0 {
            continue;
        }
        let d = e2.dot(q) / det;
        if d > 0.0 {
            out.push(d);
        }
    }
    out.sort_by(f64::total_cmp);
    out
}

/// The clearance of a pair, measured in its section through the axis (the plane y = y of
/// the axis): at heights along the engaged thread, on both sides of the axis, the
/// hole's surface less the bolt's along the same ray from the axis. Returns (least, most).
fn measured_gap(bolt: &Mesh, hole: &Mesh, axis: DVec3) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut z = -3.0;
    while z > -9.5 {
        for dir in [DVec3::X, -DVec3::X] {
            let from = DVec3::new(axis.x, axis.y, z);
            let b = crossings(bolt, from, dir);
            let h = crossings(hole, from, dir);
            // The ray leaves the bolt (its first crossing) and enters the hole's wall.
            let gap = h[0] - b[0];
            lo = lo.min(gap);
            hi = hi.max(gap);
        }
        z -= 0.37;
    }
    (lo, hi)
}

#[test]
fn each_pair_is_closed_marked_and_measures_its_clearance_through_a_section() {
    let spec = CouponSpec::default();
    let c = coupon::make(&spec).unwrap();
    assert_eq!(c.parts.len(), 2 * spec.clearances_mm.len());
    assert_eq!(c.pairs.len(), spec.clearances_mm.len());
    for (k, pair) in c.pairs.iter().enumerate() {
        assert_eq!(pair.notches, k + 1);
        assert_eq!(pair.clearance_mm, spec.clearances_mm[k]);
        assert_eq!(pair.connector.nominal_diameter_mm, 12.0);
        assert_eq!(pair.connector.pitch_mm, 1.75);
        assert_eq!(pair.connector.clearance_mm, spec.clearances_mm[k]);
        let part = |role| {
            &c.parts
                .iter()
                .find(|p| p.pair == k && p.role == role)
                .unwrap()
                .mesh
        };
        let (bolt, hole) = (part(CouponRole::Bolt), part(CouponRole::Hole));
        assert_solid(bolt, &format!("pair {k} bolt"));
        assert_solid(hole, &format!("pair {k} hole"));
        // The notches: rays down the +y side at the notch height count them, on both parts.
        let b = bolt.bbox();
        let axis = DVec3::new(b.center().x, b.center().y, 0.0);
        for (m, z) in [(bolt, PLATE_MM * 0.31), (hole, -2.3)] {
            let y = axis.y + (b.max.y - axis.y) - NOTCH_MM / 2.0;
            let from = DVec3::new(b.min.x - 1.0, y, z);
            let hits = crossings(m, from, DVec3::X);
            // In and out of the solid once per notch, plus the two outer walls.
            assert_eq!(hits.len(), 2 * (k + 1) + 2, "pair {k}: {hits:?}");
        }
        let (lo, hi) = measured_gap(bolt, hole, axis);
        let c = spec.clearances_mm[k];
        eprintln!("pair {k}: clearance {c} mm measures {lo:.5}..{hi:.5} mm");
        assert!(
            (lo - c).abs() <= 0.01 && (hi - c).abs() <= 0.01,
            "pair {k}: clearance {c} mm measures {lo:.4}..{hi:.4} mm"
        );
    }
}

#[test]
fn the_coupon_command_writes_the_parts_and_refuses_bad_sizes_and_lists() {
    let out = tmp("coupon");
    let (code, stdout, err) = cli(&[
        "coupon",
        "--size",
        "M8",
        "--clearances",
        "0.15,0.25",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let j: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let pairs = j["pairs"].as_array().unwrap();
    assert_eq!(pairs.len(), 2);
    assert_eq!(pairs[1]["clearance_mm"], 0.25);
    assert_eq!(pairs[1]["notches"], 2);
    assert_eq!(pairs[0]["nominal_diameter_mm"], 8.0);
    let parts = j["parts"].as_array().unwrap();
    assert_eq!(parts.len(), 4);
    for p in parts {
        assert_eq!(p["closed"], true, "{p}");
        assert_eq!(p["fits"], true, "{p}");
        assert!(out.join(p["file"].as_str().unwrap()).exists());
    }
    let md = std::fs::read_to_string(out.join("COUPON.md")).unwrap();
    assert!(md.contains("| 2 | 0.25 |"), "{md}");
    assert!(out.join("plate-01.3mf").exists());
    for (args, needle) in [
        (
            vec!["--size", "M7"],
            "thread size M7 is not one the connector makes",
        ),
        (vec!["--size", "M3"], "thread size M3"),
        (
            vec!["--clearances", "0.1,x"],
            "clearance \"x\" is not a number",
        ),
        (
            vec!["--clearances", "0.1,3"],
            "clearance 3 mm is out of range",
        ),
        (
            vec!["--clearances", "0.1,0.1,0.1,0.1,0.1,0.1,0.1,0.1,0.1"],
            "a coupon holds 1 to 8 clearances, not 9",
        ),
    ] {
        let bad = tmp("coupon-bad");
        let mut a = vec!["coupon", "--out", bad.to_str().unwrap()];
        a.extend(args.iter().copied());
        let (code, _, err) = cli(&a);
        assert_ne!(code, 0, "{args:?}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!bad.exists(), "{args:?}: a refused coupon writes nothing");
    }
}
