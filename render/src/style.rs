//! The colours every front end draws with, so the desktop and the headset show a part in
//! the same colour.

use crate::scene::Rgba;

/// Part colours, sRGB, in tree order (leaf index): core's, which the export's pictures use.
pub use screwsplit_core::picture::PALETTE;

/// The colour of the `index`-th leaf part; toward red when it does not fit the printer.
pub fn part_color(index: usize, fits: bool) -> Rgba {
    let c = PALETTE[index % PALETTE.len()];
    let c = if fits {
        c
    } else {
        [
            ((c[0] as u16 + 230) / 2) as u8,
            (c[1] as u16 / 3) as u8,
            (c[2] as u16 / 3) as u8,
        ]
    };
    [c[0], c[1], c[2], 255]
}

/// Red of the collision region I.
pub const COLLISION_RED: Rgba = [240, 40, 40, 255];

/// The chosen region's contour C.
pub const CONTOUR: Rgba = [255, 230, 60, 255];

/// Other loops of the section's plane.
pub const OTHER_LOOPS: Rgba = [160, 160, 160, 255];

/// The centre O and the circle R.
pub const CENTER: Rgba = [255, 140, 40, 255];
