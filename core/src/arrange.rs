//! Build plates: the parts' footprints (in print orientation) packed onto as few plates of
//! the printer's bed as the packing finds, a quarter turn about the vertical allowed.
//!
//! The packing is MaxRects with the best-short-side-fit rule (Jylänki 2010, "A Thousand Ways
//! to Pack the Bin"), first fit over the plates: the footprints, largest side first, each
//! go to the first plate with room, on the free rectangle that leaves the least along its
//! shorter side. Each footprint is grown by the spacing and the bed by the spacing less two
//! edge margins, so placed parts keep the spacing between them and the margin from the
//! bed's edge. It is a heuristic (bin packing is NP-hard) and deterministic: ties go to the
//! lower index.

use glam::DVec2;
use serde::Serialize;

/// The gap between two parts on a plate, mm.
pub const PLATE_SPACING_MM: f64 = 5.0;
/// The gap between a part and the bed's edge, mm: room for the slicer's skirt
/// (PrusaSlicer's default loop runs 6 mm outside the parts' first layer, 6.6 mm to the
/// outside of its line: measured on a plate of boxes), and no more, so four 100 mm
/// squares still share a 220 mm bed. A part that fits the bed but not inside this margin
/// gets a plate of its own, centred.
pub const PLATE_EDGE_MM: f64 = 7.0;

/// One footprint placed on a plate.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Placed {
    /// Which footprint (index into the input).
    pub item: usize,
    /// The footprint's lower corner on the bed, mm (the bed spans `0..width`, `0..depth`).
    pub min_mm: DVec2,
    /// Turned a quarter turn about the vertical (counter-clockwise seen from above).
    pub rotated: bool,
    /// True when the footprint is larger than the bed (it has a plate of its own and
    /// overhangs it).
    pub oversize: bool,
}

/// One build plate.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Plate {
    /// Its parts, in the order placed.
    pub items: Vec<Placed>,
}

#[derive(Clone, Copy, Debug)]
struct Rect {
    x: f64,
    y: f64,
    w: f64,
    h: f64,
}

impl Rect {
    fn contains(&self, o: &Rect) -> bool {
        o.x >= self.x
            && o.y >= self.y
            && o.x + o.w <= self.x + self.w
            && o.y + o.h <= self.y + self.h
    }
    fn overlaps(&self, o: &Rect) -> bool {
        o.x < self.x + self.w && self.x < o.x + o.w && o.y < self.y + self.h && self.y < o.y + o.h
    }
}

/// Packs `footprints` (x and y sizes, mm, each non-negative) onto plates of `bed_mm`
/// keeping `spacing_mm` between parts and `edge_mm` from the bed's edge (see the module
/// docs). Every footprint is placed exactly once.
pub fn arrange(footprints: &[DVec2], bed_mm: DVec2, spacing_mm: f64, edge_mm: f64) -> Vec<Plate> {
    let s = spacing_mm.max(0.0);
    let bed = Rect {
        x: 0.0,
        y: 0.0,
        w: bed_mm.x - 2.0 * edge_mm + s,
        h: bed_mm.y - 2.0 * edge_mm + s,
    };
    let mut order: Vec<usize> = (0..footprints.len()).collect();
    order.sort_by(|&a, &b| {
        let (fa, fb) = (footprints[a], footprints[b]);
        fb.max_element()
            .total_cmp(&fa.max_element())
            .then((fb.x * fb.y).total_cmp(&(fa.x * fa.y)))
            .then(a.cmp(&b))
    });
    let mut plates: Vec<(Plate, Vec<Rect>)> = Vec::new();
    for i in order {
        let f = footprints[i].max(DVec2::ZERO);
        let sizes = [(f.x + s, f.y + s, false), (f.y + s, f.x + s, true)];
        let fits_empty = sizes.iter().any(|&(w, h, _)| w <= bed.w && h <= bed.h);
        if !fits_empty {
            // Alone on a plate: centred where it fits the bed itself, else overhanging.
            let turned = f.x > bed_mm.x || f.y > bed_mm.y;
            let g = if turned { DVec2::new(f.y, f.x) } else { f };
            let fits_bed = g.x <= bed_mm.x && g.y <= bed_mm.y;
            plates.push((
                Plate {
                    items: vec![Placed {
                        item: i,
                        min_mm: if fits_bed {
                            (bed_mm - g) * 0.5
                        } else {
                            DVec2::splat(edge_mm)
                        },
                        rotated: turned && fits_bed,
                        oversize: !fits_bed,
                    }],
                },
                Vec::new(),
            ));
            continue;
        }
        // The first plate with room, else a new one (where it always fits).
        let at = plates
            .iter()
            .position(|(_, free)| best_fit(free, &sizes).is_some())
            .unwrap_or_else(|| {
                plates.push((Plate::default(), vec![bed]));
                plates.len() - 1
            });
        let (plate, free) = &mut plates[at];
        if let Some((r, rotated)) = best_fit(free, &sizes) {
            place(free, r);
            plate.items.push(Placed {
                item: i,
                min_mm: DVec2::new(edge_mm + r.x, edge_mm + r.y),
                rotated,
                oversize: false,
            });
        }
    }
    plates.into_iter().map(|(p, _)| p).collect()
}

/// The free rectangle and turn leaving the least along the shorter side (then the longer).
fn best_fit(free: &[Rect], sizes: &[(f64, f64, bool); 2]) -> Option<(Rect, bool)> {
    let mut best: Option<(f64, f64, Rect, bool)> = None;
    for fr in free {
        for &(w, h, rotated) in sizes {
            if w > fr.w || h > fr.h {
                continue;
            }
            let (dw, dh) = (fr.w - w, fr.h - h);
            let (short, long) = (dw.min(dh), dw.max(dh));
            if best.is_none_or(|(bs, bl, _, _)| short < bs || (short == bs && long < bl)) {
                best = Some((
                    short,
                    long,
                    Rect {
                        x: fr.x,
                        y: fr.y,
                        w,
                        h,
                    },
                    rotated,
                ));
            }
        }
    }
    best.map(|(_, _, r, rot)| (r, rot))
}

/// Takes `used` out of the free rectangles: each one it overlaps splits into the up to four
/// maximal rectangles around it; then rectangles inside another are dropped.
fn place(free: &mut Vec<Rect>, used: Rect) {
    let mut next = Vec::with_capacity(free.len() + 4);
    for fr in free.iter() {
        if !fr.overlaps(&used) {
            next.push(*fr);
            continue;
        }
        if used.x > fr.x {
            next.push(Rect {
                w: used.x - fr.x,
                ..*fr
            });
        }
        if used.x + used.w < fr.x + fr.w {
            let x = used.x + used.w;
            next.push(Rect {
                x,
                w: fr.x + fr.w - x,
                ..*fr
            });
        }
        if used.y > fr.y {
            next.push(Rect {
                h: used.y - fr.y,
                ..*fr
            });
        }
        if used.y + used.h < fr.y + fr.h {
            let y = used.y + used.h;
            next.push(Rect {
                y,
                h: fr.y + fr.h - y,
                ..*fr
            });
        }
    }
    let mut keep = vec![true; next.len()];
    for i in 0..next.len() {
        for j in 0..next.len() {
            if i != j && keep[j] && next[j].contains(&next[i]) {
                // Of two equal rectangles keep the first.
                if !(next[i].contains(&next[j]) && i < j) {
                    keep[i] = false;
                    break;
                }
            }
        }
    }
    *free = next
        .into_iter()
        .zip(keep)
        .filter(|(_, k)| *k)
        .map(|(r, _)| r)
        .collect();
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every placed footprint inside the bed (less the edge) and no two closer than the
    /// spacing.
    fn check(fp: &[DVec2], bed: DVec2, plates: &[Plate]) {
        let mut seen = vec![0; fp.len()];
        for p in plates {
            let rects: Vec<(DVec2, DVec2)> = p
                .items
                .iter()
                .map(|it| {
                    seen[it.item] += 1;
                    let f = fp[it.item];
                    let size = if it.rotated { DVec2::new(f.y, f.x) } else { f };
                    (it.min_mm, it.min_mm + size)
                })
                .collect();
            for (it, (lo, hi)) in p.items.iter().zip(&rects) {
                if it.oversize {
                    continue;
                }
                if p.items.len() == 1 && (lo.x < PLATE_EDGE_MM || lo.y < PLATE_EDGE_MM) {
                    // Alone and larger than the bed less its edges: centred on the bed.
                    assert!(lo.x >= 0.0 && lo.y >= 0.0 && hi.x <= bed.x && hi.y <= bed.y);
                    assert!(((lo + *hi) * 0.5 - bed * 0.5).length() < 1e-9, "centred");
                    continue;
                }
                assert!(lo.x >= PLATE_EDGE_MM - 1e-9 && lo.y >= PLATE_EDGE_MM - 1e-9);
                assert!(
                    hi.x <= bed.x - PLATE_EDGE_MM + 1e-9 && hi.y <= bed.y - PLATE_EDGE_MM + 1e-9
                );
            }
            for a in 0..rects.len() {
                for b in a + 1..rects.len() {
                    let (la, ha) = rects[a];
                    let (lb, hb) = rects[b];
                    let apart = la.x >= hb.x + PLATE_SPACING_MM - 1e-9
                        || lb.x >= ha.x + PLATE_SPACING_MM - 1e-9
                        || la.y >= hb.y + PLATE_SPACING_MM - 1e-9
                        || lb.y >= ha.y + PLATE_SPACING_MM - 1e-9;
                    assert!(apart, "{:?} and {:?} are too close", rects[a], rects[b]);
                }
            }
        }
        assert!(seen.iter().all(|&n| n == 1), "{seen:?}");
    }

    #[test]
    fn four_100_mm_squares_share_one_220_mm_plate() {
        let fp = vec![DVec2::splat(100.0); 4];
        let bed = DVec2::splat(220.0);
        let plates = arrange(&fp, bed, PLATE_SPACING_MM, PLATE_EDGE_MM);
        check(&fp, bed, &plates);
        assert_eq!(plates.len(), 1);
        // A fifth needs a second plate: five 100 mm squares cannot share 210 mm.
        let fp = vec![DVec2::splat(100.0); 5];
        let plates = arrange(&fp, bed, PLATE_SPACING_MM, PLATE_EDGE_MM);
        check(&fp, bed, &plates);
        assert_eq!(plates.len(), 2);
    }

    #[test]
    fn a_part_that_fits_the_bed_but_not_its_edges_is_centred_alone() {
        // 215 mm fits a 220 mm bed only inside the skirt's margin: a plate of its own.
        let fp = vec![DVec2::new(60.0, 215.0), DVec2::new(30.0, 30.0)];
        let bed = DVec2::new(220.0, 180.0);
        let plates = arrange(&fp, bed, PLATE_SPACING_MM, PLATE_EDGE_MM);
        check(&fp, bed, &plates);
        assert_eq!(plates.len(), 2);
        let alone = plates.iter().find(|p| p.items[0].item == 0).unwrap();
        assert_eq!(alone.items.len(), 1);
        assert!(alone.items[0].rotated && !alone.items[0].oversize);
        assert_eq!(alone.items[0].min_mm, DVec2::new(2.5, 60.0));
    }

    #[test]
    fn a_long_part_turns_to_fit_beside_another() {
        // 200 × 60 and 60 × 200 on 220 × 140: the second must turn to lie beside the first.
        let fp = vec![DVec2::new(200.0, 60.0), DVec2::new(60.0, 200.0)];
        let bed = DVec2::new(220.0, 140.0);
        let plates = arrange(&fp, bed, PLATE_SPACING_MM, PLATE_EDGE_MM);
        check(&fp, bed, &plates);
        assert_eq!(plates.len(), 1);
        assert!(plates[0].items.iter().any(|p| p.rotated));
    }

    #[test]
    fn an_oversize_part_gets_a_plate_of_its_own_and_many_small_ones_pack() {
        let mut fp = vec![DVec2::new(300.0, 50.0)];
        fp.extend((0..40).map(|i| DVec2::new(20.0 + (i % 7) as f64 * 3.0, 15.0 + (i % 5) as f64)));
        let bed = DVec2::splat(220.0);
        let plates = arrange(&fp, bed, PLATE_SPACING_MM, PLATE_EDGE_MM);
        check(&fp, bed, &plates);
        let over: Vec<_> = plates
            .iter()
            .filter(|p| p.items.iter().any(|i| i.oversize))
            .collect();
        assert_eq!(over.len(), 1);
        assert_eq!(over[0].items.len(), 1);
        // 40 small footprints (about 35 × 25 mm with spacing) fit one 210 mm plate.
        assert_eq!(plates.len(), 2);
    }
}
