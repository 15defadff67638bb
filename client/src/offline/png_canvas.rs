//! What every genu PNG shares: the embedded font and the RGB-buffer-to-PNG encoding, so the
//! session report and the radiograph diagram never depend on the machine's fonts.

use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::FontStyle;

/// The smallest PNG genu draws, (width, height) px: below it the text no longer fits.
pub const MIN_SIZE_PX: (u32, u32) = (480, 360);
/// The largest, px: a bound on the RGB buffer (192 MB at 8000 × 8000).
pub const MAX_SIZE_PX: (u32, u32) = (8000, 8000);

/// Whether (width, height) lies within [`MIN_SIZE_PX`]…[`MAX_SIZE_PX`].
pub fn size_in_range((width, height): (u32, u32)) -> bool {
    (MIN_SIZE_PX.0..=MAX_SIZE_PX.0).contains(&width)
        && (MIN_SIZE_PX.1..=MAX_SIZE_PX.1).contains(&height)
}

/// The family name the drawings use; [`register_font`] binds it to the embedded DejaVu Sans.
pub const FONT: &str = "sans-serif";

/// Registers the embedded font (DejaVu Sans, from the `dejavu` crate) once per process;
/// `Err` when it did not load.
pub fn register_font() -> Result<(), String> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err("the embedded DejaVu Sans font did not load".to_string())
    }
}

/// Encodes an 8-bit RGB buffer of `width` × `height` as PNG bytes.
pub fn encode_rgb(rgb: &[u8], width: u32, height: u32) -> Result<Vec<u8>, String> {
    let mut png_bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut png_bytes, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
    writer.write_image_data(rgb).map_err(|e| e.to_string())?;
    writer.finish().map_err(|e| e.to_string())?;
    Ok(png_bytes)
}

/// A chart of a genu PNG over two `f64` axes.
pub type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A chart over `x` × `y` with the caption, margins and label areas every genu plot uses,
/// sized to the text; `Err` is plotters' message.
pub fn chart<'a, 'b>(
    area: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    caption: String,
    text_px: u32,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
) -> Result<Chart<'a, 'b>, String> {
    ChartBuilder::on(area)
        .caption(caption, (FONT, text_px + 2))
        .margin(text_px / 2 + 4)
        .x_label_area_size(text_px * 2 + 6)
        .y_label_area_size(text_px * 4)
        .build_cartesian_2d(x, y)
        .map_err(|e| e.to_string())
}
