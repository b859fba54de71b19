//! Section centres on shapes with known answers: disc, square, L-shape, annulus.

use std::f64::consts::PI;

use glam::DVec2;
use screwsplit_core::center::{inscribed_center, k3m_center, PolygonWithHoles};

fn circle(c: DVec2, r: f64, n: usize, ccw: bool) -> Vec<DVec2> {
    let mut v: Vec<DVec2> = (0..n)
        .map(|i| {
            let t = 2.0 * PI * i as f64 / n as f64;
            c + DVec2::new(t.cos(), t.sin()) * r
        })
        .collect();
    if !ccw {
        v.reverse();
    }
    v
}

fn poly(rings: Vec<Vec<DVec2>>) -> PolygonWithHoles {
    PolygonWithHoles { rings }
}

/// Brute force: the best distance on a fine grid (a lower bound of the true maximum).
fn grid_max(p: &PolygonWithHoles, n: usize) -> f64 {
    let (lo, hi) = p.bounds();
    let mut best = 0.0f64;
    for i in 0..=n {
        for j in 0..=n {
            let q = lo + (hi - lo) * DVec2::new(i as f64 / n as f64, j as f64 / n as f64);
            best = best.max(p.signed_distance(q));
        }
    }
    best
}

struct Case {
    name: &'static str,
    poly: PolygonWithHoles,
    size: f64,
    r_true: f64,
    /// Where the centre must be (None: anywhere with R = r_true, e.g. the annulus).
    center: Option<DVec2>,
    /// For the annulus: the centre's distance from the origin.
    radius_of_centre: Option<f64>,
}

fn cases() -> Vec<Case> {
    let l = vec![
        DVec2::new(0.0, 0.0),
        DVec2::new(100.0, 0.0),
        DVec2::new(100.0, 40.0),
        DVec2::new(40.0, 40.0),
        DVec2::new(40.0, 100.0),
        DVec2::new(0.0, 100.0),
    ];
    let c_l = 40.0 * 2f64.sqrt() / (1.0 + 2f64.sqrt());
    vec![
        Case {
            name: "disc",
            poly: poly(vec![circle(DVec2::new(10.0, -5.0), 50.0, 720, true)]),
            size: 100.0,
            r_true: 50.0 * (PI / 720.0).cos(),
            center: Some(DVec2::new(10.0, -5.0)),
            radius_of_centre: None,
        },
        Case {
            name: "square",
            poly: poly(vec![vec![
                DVec2::new(-50.0, -50.0),
                DVec2::new(50.0, -50.0),
                DVec2::new(50.0, 50.0),
                DVec2::new(-50.0, 50.0),
            ]]),
            size: 100.0,
            r_true: 50.0,
            center: Some(DVec2::ZERO),
            radius_of_centre: None,
        },
        Case {
            name: "L-shape",
            poly: poly(vec![l]),
            size: 100.0,
            r_true: c_l,
            center: Some(DVec2::new(c_l, c_l)),
            radius_of_centre: None,
        },
        Case {
            name: "annulus",
            poly: poly(vec![
                circle(DVec2::ZERO, 50.0, 720, true),
                circle(DVec2::ZERO, 20.0, 720, false),
            ]),
            size: 100.0,
            r_true: 15.0,
            center: None,
            radius_of_centre: Some(35.0),
        },
    ]
}

#[test]
fn inscribed_centre_is_the_true_maximum() {
    for c in cases() {
        let got = inscribed_center(&c.poly, 1e-4).unwrap();
        let tol = 0.005 * c.size;
        assert!(
            (got.radius_mm - c.r_true).abs() <= tol,
            "{}: R {} vs {}",
            c.name,
            got.radius_mm,
            c.r_true
        );
        // No grid point does better than the answer (beyond the grid's own resolution).
        assert!(
            grid_max(&c.poly, 200) <= got.radius_mm + 1e-9,
            "{}: grid beats it",
            c.name
        );
        if let Some(p) = c.center {
            assert!(
                (got.point - p).length() <= tol,
                "{}: centre {:?} vs {:?}",
                c.name,
                got.point,
                p
            );
        }
        if let Some(rc) = c.radius_of_centre {
            assert!(
                (got.point.length() - rc).abs() <= tol,
                "{}: centre at {:?}",
                c.name,
                got.point
            );
        }
    }
}

#[test]
fn k3m_centre_peels_to_the_middle() {
    for c in cases() {
        let got = k3m_center(&c.poly, 256).unwrap();
        let px = c.size / 256.0;
        // The peel stops within a few pixels of the middle; its R is exact for its point.
        assert!(c.poly.contains(got.point), "{}: outside", c.name);
        assert!((got.radius_mm - c.poly.boundary_distance(got.point)).abs() < 1e-9);
        match c.name {
            "disc" | "square" => {
                let p = c.center.unwrap();
                assert!(
                    (got.point - p).length() <= 3.0 * px,
                    "{}: {:?} vs {:?}",
                    c.name,
                    got.point,
                    p
                );
                assert!(
                    got.radius_mm >= c.r_true - 3.0 * px,
                    "{}: R {}",
                    c.name,
                    got.radius_mm
                );
            }
            "annulus" => {
                assert!(
                    (got.point.length() - 35.0).abs() <= 5.0 * px,
                    "annulus centre at r={}",
                    got.point.length()
                );
                assert!(got.radius_mm >= 15.0 - 5.0 * px);
            }
            _ => {
                // L-shape: the peel's last pixel lies in the corner square (where the arms
                // meet), with most of the true R.
                assert!(
                    got.point.x < 45.0 && got.point.y < 45.0,
                    "L: {:?}",
                    got.point
                );
                assert!(got.radius_mm >= 0.8 * c.r_true, "L: R {}", got.radius_mm);
            }
        }
        // Never better than the true maximum.
        assert!(got.radius_mm <= c.r_true + 1e-6, "{}", c.name);
    }
}
