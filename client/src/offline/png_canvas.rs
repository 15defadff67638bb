//! What every genu PNG shares: the embedded font and the RGB-buffer-to-PNG encoding, so the
//! session report and the radiograph diagram never depend on the machine's fonts.

use std::sync::OnceLock;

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
