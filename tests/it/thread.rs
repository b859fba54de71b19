//! Measures generated bolts against ISO 68-1: major and minor diameter, pitch, flank angle.

use glam::{DVec2, DVec3};
use screwsplit_core::contour::{self, Section};
use screwsplit_core::thread::{iso_coarse_pitch, Handedness, IsoProfile, ThreadedSolid};
use screwsplit_core::tolerance::Tolerances;

use crate::support::*;

struct Measured {
    major: f64,
    minor: f64,
    pitch: f64,
    flank_deg: f64,
}

/// Cuts the bolt with the plane y = 0 (through its axis) and reads the profile of the
/// x > 0 half from the contour.
fn measure(d: f64, p: f64) -> Measured {
    let len = 12.0 * p;
    let bolt = ThreadedSolid {
        profile: IsoProfile {
            major_diameter_mm: d,
            pitch_mm: p,
        },
        radial_offset_mm: 0.0,
        handedness: Handedness::Right,
        z_start_mm: 0.0,
        z_end_mm: len,
        thread_from_mm: f64::NEG_INFINITY,
        top_radius_mm: 1e9,
        bottom_radius_mm: 1e9,
        countersink: None,
    }
    .mesh(48);
    assert_solid(&bolt, "bolt");
    let s = Section::new(DVec3::ZERO, DVec3::Y, 1.0).unwrap();
    let c = contour::compute(&bolt, &s, &Tolerances::default()).unwrap();
    // (z, r) points of the right half, away from the ends.
    let mut pts: Vec<DVec2> = Vec::new();
    for l in &c.loops {
        for q in &l.points {
            if q.x > 0.0 && q.z > 2.0 * p && q.z < len - 2.0 * p {
                pts.push(DVec2::new(q.z, q.x));
            }
        }
    }
    pts.sort_by(|a, b| a.x.total_cmp(&b.x));
    let r_max = pts.iter().map(|q| q.y).fold(f64::MIN, f64::max);
    let r_min = pts.iter().map(|q| q.y).fold(f64::MAX, f64::min);
    // Crest centres: mean z of each run of points at r_max.
    let mut crests = Vec::new();
    let mut run: Vec<f64> = Vec::new();
    for q in &pts {
        if (q.y - r_max).abs() < 1e-9 {
            run.push(q.x);
        } else if !run.is_empty() {
            crests.push(run.iter().sum::<f64>() / run.len() as f64);
            run.clear();
        }
    }
    // The first and last runs may be cut short by the window: use the whole crests between.
    let crests = &crests[1..crests.len() - 1];
    let gaps: Vec<f64> = crests.windows(2).map(|w| w[1] - w[0]).collect();
    let pitch = gaps.iter().sum::<f64>() / gaps.len() as f64;
    for g in &gaps {
        assert!((g - pitch).abs() < 1e-6, "uneven pitch {gaps:?}");
    }
    // Flank: consecutive points strictly between root and crest.
    let mut angles = Vec::new();
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let dr = (b.y - a.y).abs();
        if dr > 1e-6 {
            angles.push((b.x - a.x).abs().atan2(dr).to_degrees());
        }
    }
    let half = angles.iter().sum::<f64>() / angles.len() as f64;
    for a in &angles {
        assert!(
            (a - half).abs() < 0.01,
            "flank segments disagree: {angles:?}"
        );
    }
    Measured {
        major: 2.0 * r_max,
        minor: 2.0 * r_min,
        pitch,
        flank_deg: 2.0 * half,
    }
}

#[test]
fn m8_and_m12_match_iso_68_1() {
    for (d, p) in [(8.0, 1.25), (12.0, 1.75)] {
        assert_eq!(iso_coarse_pitch(d), p);
        let m = measure(d, p);
        let h = p * 3f64.sqrt() / 2.0;
        let minor = d - 2.0 * 5.0 * h / 8.0;
        assert!((m.major - d).abs() <= 0.01, "M{d}: major {}", m.major);
        assert!(
            (m.minor - minor).abs() <= 0.01,
            "M{d}: minor {} vs {minor}",
            m.minor
        );
        assert!((m.pitch - p).abs() <= 0.01, "M{d}: pitch {}", m.pitch);
        assert!(
            (m.flank_deg - 60.0).abs() <= 0.5,
            "M{d}: flank {}",
            m.flank_deg
        );
    }
}

#[test]
fn iso_pitch_table_and_profile() {
    assert_eq!(iso_coarse_pitch(5.0), 0.8);
    assert_eq!(iso_coarse_pitch(30.0), 3.5);
    assert_eq!(iso_coarse_pitch(31.0), 3.5);
    let pr = IsoProfile {
        major_diameter_mm: 10.0,
        pitch_mm: 1.5,
    };
    assert!((pr.radius_at(0.0) - 5.0).abs() < 1e-12);
    assert!((pr.radius_at(0.75) - pr.minor_diameter_mm() / 2.0).abs() < 1e-12);
    assert!((pr.radius_at(1.5 + 0.1) - pr.radius_at(0.1)).abs() < 1e-12);
}
