//! A webcam through Video4Linux2 (`--camera v4l2:/dev/videoN[:WxH]`): the
//! device is asked for YUYV, MJPEG or RGB24 at the wanted size, frames come
//! through memory-mapped buffers and are turned into RGB. Every failure
//! names the device.

use std::path::{Path, PathBuf};
use std::time::Duration;

use image::RgbImage;
use v4l::buffer::Type;
use v4l::io::mmap::Stream;
use v4l::io::traits::CaptureStream;
use v4l::video::Capture;
use v4l::{Device, FourCC};

use crate::game::seams::FrameSource;

/// How long a frame may take to arrive.
pub const FRAME_TIMEOUT: Duration = Duration::from_secs(5);

/// Pixel formats asked for, in order of preference.
const FORMATS: [&[u8; 4]; 3] = [b"YUYV", b"MJPG", b"RGB3"];

/// A V4L2 capture device.
pub struct V4l2Camera {
    device: PathBuf,
    stream: Stream<'static>,
    width: u32,
    height: u32,
    fourcc: [u8; 4],
    /// Kept open while the stream runs.
    _dev: Device,
}

impl V4l2Camera {
    /// Opens the device at `size` (else its current size) in the first pixel
    /// format it accepts.
    ///
    /// # Errors
    /// No such device, not a capture device, no usable format or size.
    pub fn open(device: &Path, size: Option<[u32; 2]>) -> Result<V4l2Camera, String> {
        let name = device.display();
        let err = |what: &str, e: std::io::Error| format!("--camera v4l2:{name}: {what}: {e}");
        let dev = Device::with_path(device).map_err(|e| err("cannot open", e))?;
        let caps = dev
            .query_caps()
            .map_err(|e| err("not a Video4Linux2 device", e))?;
        if !caps
            .capabilities
            .contains(v4l::capability::Flags::VIDEO_CAPTURE)
        {
            return Err(format!(
                "--camera v4l2:{name}: {} ({}) is not a video capture device",
                caps.card, caps.driver
            ));
        }
        let mut want = dev.format().map_err(|e| err("cannot read its format", e))?;
        if let Some([w, h]) = size {
            want.width = w;
            want.height = h;
        }
        let mut chosen = None;
        for f in FORMATS {
            want.fourcc = FourCC::new(f);
            let got = dev
                .set_format(&want)
                .map_err(|e| err("cannot set a format", e))?;
            if got.fourcc == want.fourcc {
                chosen = Some(got);
                break;
            }
        }
        let got = chosen
            .ok_or_else(|| format!("--camera v4l2:{name}: gives none of YUYV, MJPEG or RGB24"))?;
        if let Some([w, h]) = size {
            if [got.width, got.height] != [w, h] {
                return Err(format!(
                    "--camera v4l2:{name}: gives {}×{}, not the {w}×{h} the calibration needs",
                    got.width, got.height
                ));
            }
        }
        let mut stream = Stream::with_buffers(&dev, Type::VideoCapture, 4)
            .map_err(|e| err("cannot map its buffers", e))?;
        stream.set_timeout(FRAME_TIMEOUT);
        Ok(V4l2Camera {
            device: device.to_owned(),
            stream,
            width: got.width,
            height: got.height,
            fourcc: got.fourcc.repr,
            _dev: dev,
        })
    }
}

impl FrameSource for V4l2Camera {
    fn capture(&mut self, out: &mut RgbImage) -> Result<(), String> {
        let name = self.device.display().to_string();
        let (buf, _) = self
            .stream
            .next()
            .map_err(|e| format!("v4l2:{name}: no frame: {e}"))?;
        *out = match &self.fourcc {
            b"YUYV" => yuyv_to_rgb(buf, self.width, self.height)
                .ok_or_else(|| format!("v4l2:{name}: a short YUYV frame ({} bytes)", buf.len()))?,
            b"RGB3" => RgbImage::from_raw(self.width, self.height, buf.to_vec())
                .ok_or_else(|| format!("v4l2:{name}: a short RGB24 frame ({} bytes)", buf.len()))?,
            _ => super::camera::decode(buf, Some([self.width, self.height]), &name)?,
        };
        Ok(())
    }
}

/// YUYV 4:2:2 (Y0 U Y1 V per two pixels) to RGB, BT.601 limited range.
pub fn yuyv_to_rgb(buf: &[u8], width: u32, height: u32) -> Option<RgbImage> {
    let n = width as usize * height as usize;
    if buf.len() < n * 2 || width % 2 != 0 {
        return None;
    }
    let mut rgb = Vec::with_capacity(n * 3);
    let px = |y: u8, u: u8, v: u8| {
        let c = (f32::from(y) - 16.0) * 1.164;
        let (d, e) = (f32::from(u) - 128.0, f32::from(v) - 128.0);
        [c + 1.596 * e, c - 0.392 * d - 0.813 * e, c + 2.017 * d]
            .map(|x| x.clamp(0.0, 255.0).round() as u8)
    };
    for q in buf[..n * 2].chunks_exact(4) {
        rgb.extend_from_slice(&px(q[0], q[1], q[3]));
        rgb.extend_from_slice(&px(q[2], q[1], q[3]));
    }
    RgbImage::from_raw(width, height, rgb)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yuyv_grey_and_colour() {
        // Two pixels: white and black, no chroma.
        let img = yuyv_to_rgb(&[235, 128, 16, 128], 2, 1).unwrap();
        assert_eq!(img.get_pixel(0, 0).0, [255, 255, 255]);
        assert_eq!(img.get_pixel(1, 0).0, [0, 0, 0]);
        // Red-ish: V high.
        let red = yuyv_to_rgb(&[81, 90, 81, 240], 2, 1).unwrap();
        let p = red.get_pixel(0, 0).0;
        assert!(p[0] > 200 && p[1] < 40 && p[2] < 60, "{p:?}");
        assert!(yuyv_to_rgb(&[1, 2, 3], 2, 1).is_none(), "a short frame");
    }

    #[test]
    fn a_device_that_is_not_a_camera_is_named() {
        let e = V4l2Camera::open(Path::new("/dev/null"), None)
            .err()
            .unwrap();
        assert!(e.contains("/dev/null"), "{e}");
        let e = V4l2Camera::open(Path::new("/dev/video-none"), None)
            .err()
            .unwrap();
        assert!(
            e.contains("/dev/video-none") && e.contains("cannot open"),
            "{e}"
        );
    }
}
