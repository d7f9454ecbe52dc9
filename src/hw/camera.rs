//! Camera sources for a real table (`--camera SPEC`):
//!
//! - `file:PATH` — the image file, re-read for every frame (a webcam tool
//!   that keeps overwriting one snapshot, or a single test frame);
//! - `dir:PATH` — the image files of a folder in name order, one per frame
//!   (recorded frames); the last one repeats once they run out;
//! - `http://HOST:PORT/PATH` — one GET per frame, PNG or JPEG, as phone
//!   webcam apps and mjpg-streamer (`?action=snapshot`) serve them;
//! - `v4l2:/dev/videoN[:WxH]` — a webcam through Video4Linux2 (YUYV, MJPEG
//!   or RGB24, memory-mapped buffers).
//!
//! Every frame must have the calibration's resolution; every read is
//! bounded (size, time) and a failure names the source.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::time::Duration;

use image::RgbImage;

use crate::game::seams::FrameSource;

/// The largest image accepted, bytes (a 640×480 PNG is under 1 MB).
pub const MAX_IMAGE_BYTES: usize = 32 * 1024 * 1024;
/// How long an HTTP snapshot may take, in all.
pub const HTTP_TIMEOUT: Duration = Duration::from_secs(5);

/// Which camera: parsed from `--camera`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CameraSpec {
    Twin,
    File(PathBuf),
    Dir(PathBuf),
    Http {
        host: String,
        port: u16,
        path: String,
    },
    V4l2 {
        device: PathBuf,
        size: Option<[u32; 2]>,
    },
}

impl std::str::FromStr for CameraSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<CameraSpec, String> {
        if s == "twin" {
            return Ok(CameraSpec::Twin);
        }
        if let Some(p) = s.strip_prefix("file:") {
            return Ok(CameraSpec::File(p.into()));
        }
        if let Some(p) = s.strip_prefix("dir:") {
            return Ok(CameraSpec::Dir(p.into()));
        }
        if s.starts_with("http://") {
            let u = super::http::Url::parse(s).map_err(|e| format!("--camera {e}"))?;
            return Ok(CameraSpec::Http {
                host: u.host,
                port: u.port,
                path: u.path,
            });
        }
        if let Some(rest) = s.strip_prefix("v4l2:") {
            let (device, size) = match rest.rsplit_once(':') {
                Some((d, wh)) if wh.contains('x') => {
                    let (w, h) = wh.split_once('x').unwrap_or((wh, ""));
                    let n = |v: &str| {
                        v.parse::<u32>()
                            .ok()
                            .filter(|x| (16..=8192).contains(x))
                            .ok_or_else(|| {
                                format!("--camera {s:?}: size {wh:?} is not WxH (e.g. 640x480)")
                            })
                    };
                    (d, Some([n(w)?, n(h)?]))
                }
                _ => (rest, None),
            };
            if device.is_empty() {
                return Err(format!("--camera {s:?}: expected v4l2:/dev/videoN[:WxH]"));
            }
            return Ok(CameraSpec::V4l2 {
                device: device.into(),
                size,
            });
        }
        if s.starts_with("https://") {
            return Err(format!(
                "--camera {s:?}: HTTPS is not supported; use http:// on the local network"
            ));
        }
        Err(format!(
            "--camera {s:?}: expected twin, file:PATH, dir:PATH, http://HOST:PORT/PATH or v4l2:/dev/videoN[:WxH]"
        ))
    }
}

impl CameraSpec {
    /// Opens a real camera source (`twin` is the twin's own camera, built elsewhere).
    ///
    /// # Errors
    /// A folder with no images, or `twin`.
    /// Frames must be `resolution` (the calibration's) when given.
    pub fn open(&self, resolution: Option<[u32; 2]>) -> Result<Box<dyn FrameSource>, String> {
        Ok(match self {
            CameraSpec::Twin => return Err("the twin's camera is built with the twin".into()),
            CameraSpec::File(p) => Box::new(FileCamera {
                path: p.clone(),
                resolution,
            }),
            CameraSpec::Dir(d) => Box::new(DirCamera::open(d, resolution)?),
            CameraSpec::Http { host, port, path } => Box::new(HttpCamera {
                host: host.clone(),
                port: *port,
                path: path.clone(),
                resolution,
            }),
            #[cfg(feature = "v4l2")]
            CameraSpec::V4l2 { device, size } => {
                Box::new(super::v4l2::V4l2Camera::open(device, size.or(resolution))?)
            }
            #[cfg(not(feature = "v4l2"))]
            CameraSpec::V4l2 { device, .. } => {
                return Err(format!(
                    "--camera v4l2:{}: this build has no Video4Linux2 support: build with `cargo build --release --features v4l2` (needs Debian's libclang-dev), or serve the webcam as HTTP snapshots",
                    device.display()
                ))
            }
        })
    }
}

/// Decodes a PNG or JPEG of the expected size.
#[cfg_attr(not(feature = "v4l2"), allow(dead_code))]
pub(super) fn decode(
    bytes: &[u8],
    resolution: Option<[u32; 2]>,
    source: &str,
) -> Result<RgbImage, String> {
    let img = image::load_from_memory(bytes)
        .map_err(|e| format!("{source}: not a PNG or JPEG image: {e}"))?
        .to_rgb8();
    let Some(resolution) = resolution else {
        return Ok(img);
    };
    if [img.width(), img.height()] != resolution {
        return Err(format!(
            "{source}: a {}×{} frame, but the calibration is for {}×{}",
            img.width(),
            img.height(),
            resolution[0],
            resolution[1]
        ));
    }
    Ok(img)
}

fn read_file(path: &Path) -> Result<Vec<u8>, String> {
    let f = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut bytes = Vec::new();
    f.take(MAX_IMAGE_BYTES as u64 + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    if bytes.len() > MAX_IMAGE_BYTES {
        return Err(format!(
            "{}: larger than {MAX_IMAGE_BYTES} bytes",
            path.display()
        ));
    }
    Ok(bytes)
}

/// `file:PATH`.
pub struct FileCamera {
    pub path: PathBuf,
    pub resolution: Option<[u32; 2]>,
}

impl FrameSource for FileCamera {
    fn capture(&mut self, out: &mut RgbImage) -> Result<(), String> {
        let bytes = read_file(&self.path)?;
        *out = decode(&bytes, self.resolution, &self.path.display().to_string())?;
        Ok(())
    }
}

/// `dir:PATH`.
pub struct DirCamera {
    files: Vec<PathBuf>,
    next: usize,
    resolution: Option<[u32; 2]>,
}

impl DirCamera {
    /// The folder's PNG and JPEG files, in name order.
    ///
    /// # Errors
    /// An unreadable folder, or one with no images.
    pub fn open(dir: &Path, resolution: Option<[u32; 2]>) -> Result<DirCamera, String> {
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| format!("--camera dir:{}: {e}", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                    matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg")
                })
            })
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(format!(
                "--camera dir:{}: no .png or .jpg files there",
                dir.display()
            ));
        }
        Ok(DirCamera {
            files,
            next: 0,
            resolution,
        })
    }
}

impl FrameSource for DirCamera {
    fn capture(&mut self, out: &mut RgbImage) -> Result<(), String> {
        let i = self.next.min(self.files.len() - 1);
        self.next += 1;
        let p = &self.files[i];
        *out = decode(&read_file(p)?, self.resolution, &p.display().to_string())?;
        Ok(())
    }
}

/// `http://HOST:PORT/PATH`: one GET per frame.
pub struct HttpCamera {
    pub host: String,
    pub port: u16,
    pub path: String,
    pub resolution: Option<[u32; 2]>,
}

impl HttpCamera {
    fn url(&self) -> super::http::Url {
        super::http::Url {
            host: self.host.clone(),
            port: self.port,
            path: self.path.clone(),
        }
    }

    fn get(&self) -> Result<Vec<u8>, String> {
        self.url()
            .request(None, "image/png, image/jpeg", HTTP_TIMEOUT, MAX_IMAGE_BYTES)
    }
}

impl FrameSource for HttpCamera {
    fn capture(&mut self, out: &mut RgbImage) -> Result<(), String> {
        let body = self.get()?;
        *out = decode(&body, self.resolution, &self.url().to_string())?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_or_say_why_not() {
        assert_eq!("twin".parse::<CameraSpec>(), Ok(CameraSpec::Twin));
        assert_eq!(
            "http://127.0.0.1:8080/?action=snapshot".parse::<CameraSpec>(),
            Ok(CameraSpec::Http {
                host: "127.0.0.1".into(),
                port: 8080,
                path: "/?action=snapshot".into()
            })
        );
        assert_eq!(
            "dir:frames".parse::<CameraSpec>(),
            Ok(CameraSpec::Dir("frames".into()))
        );
        assert_eq!(
            "v4l2:/dev/video0:640x480".parse::<CameraSpec>(),
            Ok(CameraSpec::V4l2 {
                device: "/dev/video0".into(),
                size: Some([640, 480])
            })
        );
        for bad in [
            "cam0",
            "http://:80/",
            "http://h:x/",
            "v4l2:",
            "v4l2:/dev/video0:640x0",
        ] {
            assert!(bad.parse::<CameraSpec>().is_err(), "{bad}");
        }
    }
}
