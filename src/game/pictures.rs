//! Pictures a person checks after a game: the contact sheet.

/// Size of one frame on the contact sheet, pixels.
pub(super) const THUMB_W: u32 = 160;
pub(super) const THUMB_H: u32 = 120;
/// Frames per row of the contact sheet.
const SHEET_COLUMNS: u32 = 8;

/// All plies' frames on one sheet, left to right, top to bottom.
pub fn contact_sheet(thumbs: &[image::RgbImage]) -> image::RgbImage {
    let n = thumbs.len().max(1) as u32;
    let rows = n.div_ceil(SHEET_COLUMNS);
    let mut sheet = image::RgbImage::from_pixel(
        SHEET_COLUMNS * (THUMB_W + 4) + 4,
        rows * (THUMB_H + 4) + 4,
        image::Rgb([30, 30, 30]),
    );
    for (i, t) in thumbs.iter().enumerate() {
        let (c, r) = (i as u32 % SHEET_COLUMNS, i as u32 / SHEET_COLUMNS);
        image::imageops::overlay(
            &mut sheet,
            t,
            (4 + c * (THUMB_W + 4)) as i64,
            (4 + r * (THUMB_H + 4)) as i64,
        );
    }
    sheet
}
