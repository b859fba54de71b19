//! Stage 2: the section centre O and the inscribed radius R (SPEC §2.4, paper §4.2).
//!
//! Two methods over the same polygon-with-holes in plane coordinates:
//! - [`k3m_center`]: the paper's simplified K3M onion peel on a raster of the region.
//! - [`inscribed_center`]: the pole of inaccessibility, the centre of the largest inscribed
//!   circle, found by a best-first quadtree search to a set precision.
//!
//! R is always measured exactly: the distance from O to the polygon's boundary.

use std::collections::BinaryHeap;

use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::geom;

/// Which centre the pipeline uses for the bolt.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CenterMethod {
    /// Largest inscribed circle (maximizes R). The default.
    #[default]
    Inscribed,
    /// The paper's simplified K3M peel.
    K3m,
}

/// A polygon with holes in plane coordinates (mm): `rings[0]` the outer boundary, the rest
/// holes. Orientation does not matter here.
#[derive(Clone, Debug, Default)]
pub struct PolygonWithHoles {
    /// Rings, outer first.
    pub rings: Vec<Vec<DVec2>>,
}

impl PolygonWithHoles {
    /// True when `p` is inside (even-odd over all rings).
    pub fn contains(&self, p: DVec2) -> bool {
        let mut inside = false;
        for ring in &self.rings {
            let n = ring.len();
            for i in 0..n {
                let a = ring[i];
                let b = ring[(i + 1) % n];
                if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x)
                {
                    inside = !inside;
                }
            }
        }
        inside
    }
    /// Distance from `p` to the boundary, mm.
    pub fn boundary_distance(&self, p: DVec2) -> f64 {
        self.rings
            .iter()
            .map(|r| geom::distance_to_polygon(r, p))
            .fold(f64::INFINITY, f64::min)
    }
    /// Signed distance: positive inside, negative outside, mm.
    pub fn signed_distance(&self, p: DVec2) -> f64 {
        let d = self.boundary_distance(p);
        if self.contains(p) {
            d
        } else {
            -d
        }
    }
    /// Bounding box `(min, max)`.
    pub fn bounds(&self) -> (DVec2, DVec2) {
        let mut lo = DVec2::splat(f64::INFINITY);
        let mut hi = DVec2::splat(f64::NEG_INFINITY);
        for p in self.rings.iter().flatten() {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        (lo, hi)
    }
}

/// A centre and its inscribed radius.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Center {
    /// The centre in plane coordinates, mm.
    pub point: DVec2,
    /// Distance to the boundary, mm.
    pub radius_mm: f64,
}

#[derive(PartialEq)]
struct Cell {
    c: DVec2,
    h: f64,
    d: f64,
    max: f64,
}
impl Eq for Cell {}
impl PartialOrd for Cell {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Cell {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.max.total_cmp(&o.max)
    }
}

/// The largest inscribed circle's centre, to within `precision_rel` × the polygon's size.
///
/// Precondition: the polygon has positive area. The answer's radius is within
/// `precision` of the true maximum (the search's bound), and is exactly the distance to
/// the boundary of the returned point.
pub fn inscribed_center(poly: &PolygonWithHoles, precision_rel: f64) -> Result<Center> {
    let (lo, hi) = poly.bounds();
    let size = hi - lo;
    if !(size.x > 0.0 && size.y > 0.0) {
        return Err(Error::Section("the cross-section has no area".into()));
    }
    let precision = precision_rel * size.max_element();
    let cell_size = size.min_element();
    let h = cell_size / 2.0;
    let mk = |c: DVec2, h: f64| {
        let d = poly.signed_distance(c);
        Cell {
            c,
            h,
            d,
            max: d + h * std::f64::consts::SQRT_2,
        }
    };
    let mut heap = BinaryHeap::new();
    let mut x = lo.x;
    while x < hi.x {
        let mut y = lo.y;
        while y < hi.y {
            heap.push(mk(DVec2::new(x + h, y + h), h));
            y += cell_size;
        }
        x += cell_size;
    }
    // Seed with the area centroid of the outer ring and with the box centre.
    let outer = &poly.rings[0];
    let mut best = mk((lo + hi) * 0.5, 0.0);
    let centroid = ring_centroid(outer);
    let c2 = mk(centroid, 0.0);
    if c2.d > best.d {
        best = c2;
    }
    let mut iterations = 0usize;
    while let Some(cell) = heap.pop() {
        if cell.d > best.d {
            best = Cell { ..cell };
        }
        if cell.max - best.d <= precision {
            continue;
        }
        iterations += 1;
        if iterations > 1_000_000 {
            break;
        }
        let h2 = cell.h / 2.0;
        for (dx, dy) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
            heap.push(mk(cell.c + DVec2::new(dx * h2, dy * h2), h2));
        }
    }
    if best.d <= 0.0 {
        return Err(Error::Section(
            "could not find a point inside the cross-section".into(),
        ));
    }
    Ok(Center {
        point: best.c,
        radius_mm: best.d,
    })
}

fn ring_centroid(ring: &[DVec2]) -> DVec2 {
    let mut a = 0.0;
    let mut c = DVec2::ZERO;
    for i in 0..ring.len() {
        let p = ring[i];
        let q = ring[(i + 1) % ring.len()];
        let f = p.perp_dot(q);
        a += f;
        c += (p + q) * f;
    }
    if a.abs() < 1e-300 {
        return ring.first().copied().unwrap_or(DVec2::ZERO);
    }
    c / (3.0 * a)
}

/// The paper's simplified K3M centre (§4.2), on a raster with `resolution_px` pixels
/// across the longer side of the polygon's box.
///
/// Phase 0 marks every foreground pixel with 1–7 of its 8 neighbours set; phase 1 clears
/// each marked pixel that has 2–7 neighbours (all judged on the image at the start of the
/// phase). Repeat until one pixel is left. The paper does not say what happens when a pass
/// would remove nothing, or every remaining pixel at once (a 2×2 block, a 1-pixel ring):
/// we then stop before that pass and take the remaining pixel nearest the remaining
/// pixels' mean. The
/// centre is that pixel's centre; R its exact distance to the polygon's boundary.
pub fn k3m_center(poly: &PolygonWithHoles, resolution_px: usize) -> Result<Center> {
    let (lo, hi) = poly.bounds();
    let size = hi - lo;
    let res = resolution_px.max(8);
    let px = size.max_element() / res as f64;
    if px.is_nan() || px <= 0.0 {
        return Err(Error::Section("the cross-section has no area".into()));
    }
    // One pixel of background margin on every side.
    let w = (size.x / px).ceil() as usize + 2;
    let h = (size.y / px).ceil() as usize + 2;
    let origin = lo - DVec2::splat(px);
    let center_of =
        |i: usize, j: usize| origin + DVec2::new((i as f64 + 0.5) * px, (j as f64 + 0.5) * px);
    let mut img = vec![false; w * h];
    // Scanline fill (even-odd over all rings) at pixel centres.
    let mut xs: Vec<f64> = Vec::new();
    for j in 0..h {
        let y = center_of(0, j).y;
        xs.clear();
        for ring in &poly.rings {
            for k in 0..ring.len() {
                let a = ring[k];
                let b = ring[(k + 1) % ring.len()];
                if (a.y > y) != (b.y > y) {
                    xs.push(a.x + (y - a.y) / (b.y - a.y) * (b.x - a.x));
                }
            }
        }
        xs.sort_by(f64::total_cmp);
        for pair in xs.chunks_exact(2) {
            let i0 = ((pair[0] - origin.x) / px - 0.5).ceil().max(0.0) as usize;
            let i1 = ((pair[1] - origin.x) / px - 0.5).floor();
            if i1 < 0.0 {
                continue;
            }
            for i in i0..=(i1 as usize).min(w - 1) {
                img[j * w + i] = true;
            }
        }
    }
    // The margin stays background whatever the rounding above did, so that every
    // foreground pixel has all 8 neighbours inside the image (the peel's fast count).
    clear_border(&mut img, w, h);
    let mut fg: Vec<usize> = (0..w * h).filter(|&k| img[k]).collect();
    if fg.is_empty() {
        return Err(Error::Section(
            "the cross-section is thinner than one pixel of the K3M raster; use --center inscribed"
                .into(),
        ));
    }
    peel(&mut img, w, &mut fg);
    let mean = fg
        .iter()
        .map(|&k| center_of(k % w, k / w))
        .fold(DVec2::ZERO, |a, b| a + b)
        / fg.len() as f64;
    let pick = fg
        .iter()
        .copied()
        .min_by(|&a, &b| {
            let da = (center_of(a % w, a / w) - mean).length_squared();
            let db = (center_of(b % w, b / w) - mean).length_squared();
            da.total_cmp(&db).then(a.cmp(&b))
        })
        .ok_or_else(|| Error::Section("the K3M peel left no pixel".into()))?;
    let point = center_of(pick % w, pick / w);
    let radius_mm = if poly.contains(point) {
        poly.boundary_distance(point)
    } else {
        0.0
    };
    Ok(Center { point, radius_mm })
}

/// Foreground pixels of the `w × h` image `img` among the 8 around pixel `k`.
#[cfg(test)]
fn neighbours(img: &[bool], w: usize, h: usize, k: usize) -> usize {
    let (i, j) = ((k % w) as isize, (k / w) as isize);
    let mut n = 0;
    for dj in -1..=1 {
        for di in -1..=1 {
            if di == 0 && dj == 0 {
                continue;
            }
            let (x, y) = (i + di, j + dj);
            if x >= 0
                && y >= 0
                && (x as usize) < w
                && (y as usize) < h
                && img[y as usize * w + x as usize]
            {
                n += 1;
            }
        }
    }
    n
}

/// Sets the border pixels of the `w × h` image `img` to background ([`peel`]'s
/// precondition).
fn clear_border(img: &mut [bool], w: usize, h: usize) {
    if w == 0 || h == 0 {
        return;
    }
    for i in 0..w {
        img[i] = false;
        img[(h - 1) * w + i] = false;
    }
    for j in 0..h {
        img[j * w] = false;
        img[j * w + w - 1] = false;
    }
}

/// [`neighbours`] of a pixel off the image's border (every foreground pixel of the K3M
/// raster, whose margin is background): no bounds to test.
fn neighbours_inside(img: &[bool], w: usize, k: usize) -> usize {
    debug_assert!(k > w && k + w + 1 < img.len() && k % w != 0 && k % w != w - 1);
    let at = |i: usize| usize::from(img[i]);
    at(k - w - 1)
        + at(k - w)
        + at(k - w + 1)
        + at(k - 1)
        + at(k + 1)
        + at(k + w - 1)
        + at(k + w)
        + at(k + w + 1)
}

/// The K3M peel of `img` (`w` wide, foreground `fg` in ascending order): rounds of
/// removing the boundary pixels with 2–7 neighbours, all at once, until nothing goes or
/// the last layer would; `fg` is left holding what stays, in ascending order.
/// Precondition: the image's border pixels are background.
fn peel(img: &mut [bool], w: usize, fg: &mut Vec<usize>) {
    // The peel. Only boundary pixels (1–7 neighbours) can go, and a pixel only becomes one
    // when a neighbour goes, so each round looks at the last round's boundary and the
    // neighbours of what it removed, not at every pixel (the same rounds, in a fraction of
    // the time).
    let mut count = fg.len();
    // Every pixel counted below is foreground, so off the border (`neighbours_inside`).
    let mut marked: Vec<usize> = fg
        .iter()
        .copied()
        .filter(|&k| (1..=7).contains(&neighbours_inside(img, w, k)))
        .collect();
    let mut remove: Vec<usize> = Vec::new();
    let mut seen = vec![false; img.len()];
    let mut next: Vec<usize> = Vec::new();
    while count > 1 {
        // Phase 1: of the boundary pixels, the ones with 2–7 neighbours, judged on the
        // image as it was at the start of the phase (so the peel is symmetric, not biased
        // by scan order).
        remove.clear();
        remove.extend(
            marked
                .iter()
                .copied()
                .filter(|&k| (2..=7).contains(&neighbours_inside(img, w, k))),
        );
        if remove.is_empty() || remove.len() == count {
            // Nothing left to peel, or the last layer would go at once: stop here.
            break;
        }
        for &k in &remove {
            img[k] = false;
        }
        count -= remove.len();
        // Phase 0 of the next round: the boundary among what was on it and what touched
        // a removed pixel.
        next.clear();
        let mut consider = |k: usize, next: &mut Vec<usize>| {
            if img[k] && !seen[k] {
                seen[k] = true;
                next.push(k);
            }
        };
        for &k in &marked {
            consider(k, &mut next);
        }
        for &k in &remove {
            // A removed pixel was foreground, so off the border: its 8 neighbours are
            // inside the image.
            for n in [
                k - w - 1,
                k - w,
                k - w + 1,
                k - 1,
                k + 1,
                k + w - 1,
                k + w,
                k + w + 1,
            ] {
                consider(n, &mut next);
            }
        }
        for &k in &next {
            seen[k] = false;
        }
        next.retain(|&k| (1..=7).contains(&neighbours_inside(img, w, k)));
        next.sort_unstable();
        std::mem::swap(&mut marked, &mut next);
    }
    fg.retain(|&k| img[k]);
}

#[cfg(test)]
mod peel_tests {
    use super::*;
    use proptest::prelude::*;

    /// The peel as first written: every round scans every foreground pixel.
    fn peel_full_scan(img: &mut [bool], w: usize, h: usize, fg: &mut Vec<usize>) {
        while fg.len() > 1 {
            let marked: Vec<usize> = fg
                .iter()
                .copied()
                .filter(|&k| (1..=7).contains(&neighbours(img, w, h, k)))
                .collect();
            let remove: Vec<usize> = marked
                .iter()
                .copied()
                .filter(|&k| (2..=7).contains(&neighbours(img, w, h, k)))
                .collect();
            if remove.is_empty() || remove.len() == fg.len() {
                break;
            }
            for &k in &remove {
                img[k] = false;
            }
            fg.retain(|&k| img[k]);
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]
        /// The frontier peel leaves exactly what the full scan leaves, on random blobs
        /// (unions of discs, so with holes, necks and isolated pixels).
        #[test]
        fn the_frontier_peel_is_the_full_scan(
            discs in prop::collection::vec((0.0..40.0f64, 0.0..30.0f64, 0.5..9.0f64), 1..6),
            specks in prop::collection::vec((0usize..40, 0usize..30), 0..6),
        ) {
            let (w, h) = (40, 30);
            let mut img = vec![false; w * h];
            for j in 0..h {
                for i in 0..w {
                    let (x, y) = (i as f64, j as f64);
                    img[j * w + i] = discs.iter().any(|&(cx, cy, r)| (x - cx).powi(2) + (y - cy).powi(2) <= r * r);
                }
            }
            for (i, j) in specks {
                img[j * w + i] = true;
            }
            // The peel's precondition: a background margin, as the K3M raster has.
            clear_border(&mut img, w, h);
            let mut fg: Vec<usize> = (0..w * h).filter(|&k| img[k]).collect();
            let (mut img2, mut fg2) = (img.clone(), fg.clone());
            peel(&mut img, w, &mut fg);
            peel_full_scan(&mut img2, w, h, &mut fg2);
            prop_assert_eq!(fg, fg2);
            prop_assert_eq!(img, img2);
        }
    }
}
