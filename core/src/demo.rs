//! The embedded demo model: the CGAL teddy bear (CC0), opened 300 mm tall.

/// OBJ bytes of the demo bear (27,648 triangles, genus 0). Licence: CC0 (CGAL data).
pub const BEAR_OBJ: &[u8] = include_bytes!("../../assets/bear_teddy_cgal_27648t.obj");
/// The name the demo goes by on the command line and in project files.
pub const NAME: &str = "demo-bear";
/// Height the demo opens at, mm: taller than a 220×220×250 printer, so it needs cutting.
pub const HEIGHT_MM: f64 = 300.0;
