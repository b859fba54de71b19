//! ISO 68-1 metric thread geometry: pitch rules and closed meshes of bolts and nut holes
//! (SPEC §2.7, §8).
//!
//! A threaded solid is built in its own frame (axis +z) as a radial height field over a
//! regular (angle, height) grid: vertex (θᵢ, zⱼ) sits at the exact profile radius for its
//! position along the helix, so crests, roots and flanks are exact at every vertex. The
//! field is closed by flat end caps, which makes the mesh a closed, oriented, star-shaped
//! solid (never self-intersecting) for any profile with r > 0.

use std::f64::consts::PI;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::mesh::Mesh;

/// Thread handedness.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Handedness {
    /// Right-hand (tightens clockwise). The default.
    #[default]
    Right,
    /// Left-hand.
    Left,
}

/// ISO 261 coarse pitches by nominal diameter (mm, mm).
pub const ISO_COARSE: &[(f64, f64)] = &[
    (3.0, 0.5),
    (4.0, 0.7),
    (5.0, 0.8),
    (6.0, 1.0),
    (8.0, 1.25),
    (10.0, 1.5),
    (12.0, 1.75),
    (16.0, 2.0),
    (20.0, 2.5),
    (24.0, 3.0),
    (30.0, 3.5),
    (36.0, 4.0),
    (42.0, 4.5),
    (48.0, 5.0),
    (56.0, 5.5),
    (64.0, 6.0),
];

/// The ISO coarse pitch for a nominal diameter: the entry of the largest standard size
/// not above `d_mm` (the smallest entry below M3).
pub fn iso_coarse_pitch(d_mm: f64) -> f64 {
    ISO_COARSE
        .iter()
        .rev()
        .find(|(d, _)| *d <= d_mm + 1e-9)
        .map_or(ISO_COARSE[0].1, |&(_, p)| p)
}

/// The largest standard nominal diameter not above `d_mm`, if any.
pub fn standard_diameter_at_most(d_mm: f64) -> Option<f64> {
    ISO_COARSE
        .iter()
        .rev()
        .find(|(d, _)| *d <= d_mm + 1e-9)
        .map(|&(d, _)| d)
}

/// The basic profile of an ISO metric thread.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct IsoProfile {
    /// Nominal (major) diameter D, mm.
    pub major_diameter_mm: f64,
    /// Pitch P, mm.
    pub pitch_mm: f64,
}

impl IsoProfile {
    /// Height of the fundamental triangle, H = P·√3/2, mm.
    pub fn h_mm(&self) -> f64 {
        self.pitch_mm * 3f64.sqrt() / 2.0
    }
    /// Thread depth 5H/8, mm.
    pub fn depth_mm(&self) -> f64 {
        5.0 * self.h_mm() / 8.0
    }
    /// Basic minor diameter D − 2·5H/8, mm.
    pub fn minor_diameter_mm(&self) -> f64 {
        self.major_diameter_mm - 2.0 * self.depth_mm()
    }
    /// Radius of the basic profile at axial phase `s` (any real; periodic in P), mm.
    ///
    /// One period, starting at the centre of a crest: crest flat P/8 (centred on 0), flank
    /// 5P/16 down, root flat P/4, flank 5P/16 up. The flanks make 30° with the radial
    /// direction (a 60° thread).
    pub fn radius_at(&self, s: f64) -> f64 {
        let p = self.pitch_mm;
        let r_maj = self.major_diameter_mm / 2.0;
        let r_min = r_maj - self.depth_mm();
        let u = (s / p).rem_euclid(1.0) * p; // [0, P)
        let crest_half = p / 16.0;
        let flank = 5.0 * p / 16.0;
        let root = p / 4.0;
        if u <= crest_half {
            r_maj
        } else if u <= crest_half + flank {
            r_maj - (u - crest_half) / flank * (r_maj - r_min)
        } else if u <= crest_half + flank + root {
            r_min
        } else if u <= crest_half + 2.0 * flank + root {
            r_min + (u - crest_half - flank - root) / flank * (r_maj - r_min)
        } else {
            r_maj
        }
    }
}

/// Parameters of one threaded solid in its own frame (axis +z).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThreadedSolid {
    /// The basic profile.
    pub profile: IsoProfile,
    /// Added to the profile radius everywhere (the nut hole's clearance), mm.
    pub radial_offset_mm: f64,
    /// Handedness.
    pub handedness: Handedness,
    /// Bottom of the solid, mm.
    pub z_start_mm: f64,
    /// Top of the solid, mm.
    pub z_end_mm: f64,
    /// Below this height the radius is the minor radius + offset (an unthreaded stub), mm.
    pub thread_from_mm: f64,
    /// 45° chamfer at the top: the radius is at most `top_radius_mm + (z_end − z)`.
    pub top_radius_mm: f64,
    /// 45° chamfer at the bottom: the radius is at most `bottom_radius_mm + (z − z_start)`.
    pub bottom_radius_mm: f64,
    /// A 45° countersink at height `countersink_at_mm`: the radius is at least
    /// `countersink_radius_mm − |z − countersink_at_mm|` (for nut-hole entries).
    pub countersink: Option<(f64, f64)>,
}

impl ThreadedSolid {
    /// Radius at angle `theta_rad` and height `z_mm`.
    pub fn radius(&self, theta_rad: f64, z_mm: f64) -> f64 {
        let sign = match self.handedness {
            Handedness::Right => 1.0,
            Handedness::Left => -1.0,
        };
        let p = self.profile.pitch_mm;
        let r_min = self.profile.minor_diameter_mm() / 2.0;
        let mut r = if z_mm < self.thread_from_mm {
            r_min
        } else {
            // A right-hand helix rises P per turn: the phase at (θ, z) is z − P·θ/2π.
            self.profile
                .radius_at(z_mm - sign * p * theta_rad / (2.0 * PI))
        } + self.radial_offset_mm;
        r = r.min(self.top_radius_mm + (self.z_end_mm - z_mm));
        r = r.min(self.bottom_radius_mm + (z_mm - self.z_start_mm));
        if let Some((at, rad)) = self.countersink {
            r = r.max(rad - (z_mm - at).abs());
        }
        r
    }

    /// A closed, outward-oriented mesh of the solid: `segments` around, rows at every
    /// multiple of P/16 between the ends (anchored at z = 0, so solids that differ only in
    /// `z_start_mm` share every row above the higher start), flat caps at both ends.
    pub fn mesh(&self, segments: usize) -> Mesh {
        close_bottom(self.mesh_open_bottom(segments), segments.max(8))
    }

    /// [`ThreadedSolid::mesh`] without its bottom cap: an open surface whose one boundary
    /// is the ring at `z_start_mm`, vertices `0..n` (n = `segments.max(8)`) counter-
    /// clockwise about +z. The connector stands it on a cut face (`construct`).
    pub fn mesh_open_bottom(&self, segments: usize) -> Mesh {
        let n = segments.max(8);
        let zs = rows(self.z_start_mm, self.z_end_mm, self.profile.pitch_mm / 16.0);
        let mut positions = Vec::with_capacity(zs.len() * n + 1);
        // The angles and their sines and cosines once, not per row.
        let angles: Vec<(f64, f64, f64)> = (0..n)
            .map(|i| {
                let th = 2.0 * PI * i as f64 / n as f64;
                (th, th.cos(), th.sin())
            })
            .collect();
        for &z in &zs {
            for &(th, cos, sin) in &angles {
                let r = self.radius(th, z).max(1e-3);
                positions.push(DVec3::new(r * cos, r * sin, z));
            }
        }
        let mut triangles = Vec::with_capacity(2 * zs.len() * n);
        let id = |i: usize, j: usize| (j * n + i % n) as u32;
        let right = self.handedness == Handedness::Right;
        for j in 0..zs.len() - 1 {
            for i in 0..n {
                let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
                // Split each quad along the diagonal closest to the helix direction.
                if right {
                    triangles.push([a, b, c]);
                    triangles.push([a, c, d]);
                } else {
                    triangles.push([a, b, d]);
                    triangles.push([b, c, d]);
                }
            }
        }
        let top = positions.len() as u32;
        positions.push(DVec3::new(0.0, 0.0, *zs.last().unwrap_or(&self.z_end_mm)));
        let last = zs.len() - 1;
        for i in 0..n {
            triangles.push([top, id(i, last), id(i + 1, last)]);
        }
        Mesh {
            positions,
            triangles,
        }
    }
}

/// Row heights from `z0` to `z1`: both ends and every multiple of `dz` strictly between.
fn rows(z0: f64, z1: f64, dz: f64) -> Vec<f64> {
    let mut zs = vec![z0];
    let first = (z0 / dz).floor() as i64 + 1;
    let mut k = first;
    loop {
        let z = k as f64 * dz;
        if z >= z1 {
            break;
        }
        if z > z0 {
            zs.push(z);
        }
        k += 1;
    }
    if z1 > z0 {
        zs.push(z1);
    }
    zs
}

/// Closes an open-bottom tube (ring `0..n` at its lowest row, see
/// [`ThreadedSolid::mesh_open_bottom`]) with a fan to the ring's centre on the axis.
pub(crate) fn close_bottom(mut m: Mesh, n: usize) -> Mesh {
    let z0 = m.positions.first().map_or(0.0, |p| p.z);
    let bottom = m.positions.len() as u32;
    m.positions.push(DVec3::new(0.0, 0.0, z0));
    for i in 0..n as u32 {
        m.triangles.push([bottom, (i + 1) % n as u32, i]);
    }
    m
}

/// Angular segments for a thread of major diameter `d_mm`: about 0.8 mm chords, 32–96.
pub fn segments_for(d_mm: f64) -> usize {
    ((PI * d_mm / 0.8).round() as usize).clamp(32, 96)
}

/// A plain cylinder (for dowels and their holes), axis +z from `z0` to `z1`, with a 45°
/// chamfer of `chamfer_mm` at the top.
pub fn cylinder(radius_mm: f64, z0: f64, z1: f64, chamfer_mm: f64, segments: usize) -> Mesh {
    close_bottom(
        cylinder_open_bottom(radius_mm, z0, z1, chamfer_mm, segments),
        segments.max(8),
    )
}

/// [`cylinder`] without its bottom cap: the ring at `z0` is vertices `0..n`, counter-
/// clockwise about +z (as [`ThreadedSolid::mesh_open_bottom`]).
pub fn cylinder_open_bottom(
    radius_mm: f64,
    z0: f64,
    z1: f64,
    chamfer_mm: f64,
    segments: usize,
) -> Mesh {
    let n = segments.max(8);
    let mut zs = vec![z0];
    let zc = (z1 - chamfer_mm).max(z0 + 1e-3);
    if zc < z1 {
        zs.push(zc);
    }
    zs.push(z1);
    let mut positions = Vec::new();
    for &z in &zs {
        let r = (radius_mm - (z - zc).max(0.0)).max(1e-3);
        for i in 0..n {
            let th = 2.0 * PI * i as f64 / n as f64;
            positions.push(DVec3::new(r * th.cos(), r * th.sin(), z));
        }
    }
    let id = |i: usize, j: usize| (j * n + i % n) as u32;
    let mut triangles = Vec::new();
    for j in 0..zs.len() - 1 {
        for i in 0..n {
            triangles.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            triangles.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    let top = positions.len() as u32;
    positions.push(DVec3::new(0.0, 0.0, z1));
    let last = zs.len() - 1;
    for i in 0..n {
        triangles.push([top, id(i, last), id(i + 1, last)]);
    }
    Mesh {
        positions,
        triangles,
    }
}
