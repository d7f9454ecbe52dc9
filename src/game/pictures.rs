//! Pictures a person checks after a game: the contact sheet.

/// Size of one frame on the contact sheet, pixels.
pub(super) const THUMB_W: u32 = 160;
pub(super) const THUMB_H: u32 = 120;
/// Frames per row of the contact sheet.
const SHEET_COLUMNS: u32 = 8;

/// A frame shrunk to the contact sheet's size: each thumbnail pixel the
/// mean of the block of frame pixels it covers (a frame whose size is not a
/// whole multiple of it is resampled by `image`).
pub(super) fn thumbnail(frame: &image::RgbImage) -> image::RgbImage {
    let (w, h) = frame.dimensions();
    if w % THUMB_W != 0 || h % THUMB_H != 0 {
        return image::imageops::thumbnail(frame, THUMB_W, THUMB_H);
    }
    let (bx, by) = (w / THUMB_W, h / THUMB_H);
    let n = bx * by;
    let mut sums = vec![[0u32; 3]; THUMB_W as usize];
    let mut out = image::RgbImage::new(THUMB_W, THUMB_H);
    for ty in 0..THUMB_H {
        sums.iter_mut().for_each(|s| *s = [0; 3]);
        for y in ty * by..(ty + 1) * by {
            let row = &frame.as_raw()[(y * w * 3) as usize..((y + 1) * w * 3) as usize];
            for (s, block) in sums.iter_mut().zip(row.chunks_exact(3 * bx as usize)) {
                for px in block.chunks_exact(3) {
                    for c in 0..3 {
                        s[c] += u32::from(px[c]);
                    }
                }
            }
        }
        for (tx, s) in sums.iter().enumerate() {
            out.put_pixel(
                tx as u32,
                ty,
                image::Rgb(s.map(|v| ((v + n / 2) / n) as u8)),
            );
        }
    }
    out
}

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_thumbnail_is_the_mean_of_each_block() {
        let frame = image::RgbImage::from_fn(640, 480, |x, y| {
            image::Rgb([
                (x % 4 * 10) as u8,
                (y % 4 * 20) as u8,
                if x < 320 { 0 } else { 200 },
            ])
        });
        let t = thumbnail(&frame);
        assert_eq!(t.dimensions(), (THUMB_W, THUMB_H));
        // x % 4 averages to 15, y % 4 to 30; the halves stay apart.
        assert_eq!(t.get_pixel(0, 0).0, [15, 30, 0]);
        assert_eq!(t.get_pixel(THUMB_W - 1, THUMB_H - 1).0, [15, 30, 200]);
        let odd = image::RgbImage::new(330, 250);
        assert_eq!(thumbnail(&odd).dimensions(), (THUMB_W, THUMB_H));
    }
}
