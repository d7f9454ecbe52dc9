//! The overhead camera: an offscreen wgpu renderer of the twin, in
//! single-frame mode (a frame is rendered only when one is taken).
//!
//! It picks whatever adapter wgpu finds — a real GPU, or Mesa's software
//! rasterizers (Vulkan lavapipe, GL llvmpipe) — honouring `WGPU_BACKEND`.
//! On a GPU the device draws: GPU objects are created once; a frame writes
//! two instance buffers and a uniform, draws, resolves the 4× MSAA target
//! and reads it back. Where the adapter is a software rasterizer itself,
//! the camera's own rasterizer draws the same frames on the processor
//! (`raster`; [`Camera::render_on_processor`], `MARINEBLUE_RENDERER`). Seeded
//! realism (light, exposure, white balance, pose jitter, lens distortion,
//! blur, sensor noise) comes from the scene's `randomization` table; each
//! frame's randomness derives from (seed, frame index) only, so runs repeat.
//!
//! Frames taken only to watch ([`Camera::watch_into`]) redraw just what
//! moved since the last one, into a frame kept at the nominal pose and
//! light, and develop it into the frame's own pose and light (`reuse`).
//!
//! ```no_run
//! use marineblue::{render::Camera, scene::Scene, sim::World};
//! let scene = Scene::default_scene();
//! let world = World::new(&scene, &shakmaty::Board::default(), 1);
//! let mut camera = Camera::new(&scene, 1)?;
//! let frame = camera.capture(&world)?;
//! assert_eq!(frame.dimensions(), (640, 480));
//! # Ok::<(), marineblue::render::RenderError>(())
//! ```

static VERBOSE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Whether the graphics stack may print its own messages (`--verbose`).
pub fn set_verbose(on: bool) {
    VERBOSE.store(on, std::sync::atomic::Ordering::Relaxed);
}

fn verbose() -> bool {
    VERBOSE.load(std::sync::atomic::Ordering::Relaxed)
}

pub mod camera;
mod gpu;
pub mod mesh;
mod post;
mod raster;
mod reuse;

use image::RgbImage;
use nalgebra::{Matrix4, Quaternion, Translation3, UnitQuaternion};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

pub use camera::CameraModel;
use gpu::{FrameUniform, Gpu, Instance, Region};

use crate::scene::{Camera as CameraSpec, Lights, Randomization, Scene};
use crate::sim::world::{Visual, VisualShape};
use crate::sim::World;

/// Why a frame could not be taken.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(
        "no graphics adapter found ({0}). Install a GPU driver, or Mesa's software rasterizer: \
         `apt-get install mesa-vulkan-drivers libvulkan1` (Vulkan lavapipe); \
         WGPU_BACKEND=vulkan|gl picks a backend"
    )]
    NoAdapter(String),
    #[error("graphics device error: {0}")]
    Device(String),
    #[error("{0} objects in one frame exceed the camera's capacity of {max}", max = gpu::MAX_INSTANCES)]
    TooManyObjects(usize),
    #[error("{RENDERER_VAR}={0:?}: the renderer is `device` (the graphics adapter draws) or `processor` (the camera's own rasterizer draws); unset, the processor draws where the adapter is a software rasterizer")]
    Renderer(String),
}

/// Chooses who draws the frames: `device` or `processor` (unset: the
/// processor where the adapter is a software rasterizer, else the device).
pub const RENDERER_VAR: &str = "MARINEBLUE_RENDERER";

/// The overhead camera.
pub struct Camera {
    /// The graphics device; opened when it draws (not on a software
    /// adapter, where the processor does).
    gpu: Option<Gpu>,
    adapter_info: wgpu::AdapterInfo,
    spec: CameraSpec,
    lights: Lights,
    randomization: Randomization,
    seed: u64,
    frames_taken: u64,
    visuals: Vec<Visual>,
    cubes: Vec<Instance>,
    cylinders: Vec<Instance>,
    /// The regions of a kept frame being redrawn, each with its instances.
    batches: Vec<gpu::Batch>,
    /// Each visual's outline in the frame being drawn (parts and regions).
    outlines: Vec<reuse::Outline>,
    /// Whole frames drawn in parts ([`Camera::draw_frames_in_parts`]).
    frames_in_parts: bool,
    post: post::PostProcess,
    /// The last watching frame at the nominal pose and light (`watch_into`).
    kept: Option<reuse::KeptFrame>,
    /// Draws the frames on the processor ([`Camera::render_on_processor`]).
    raster: Option<raster::Raster>,
}

/// The per-frame random draws.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameDraws {
    pub light_gain: f64,
    pub exposure: f64,
    pub white_balance: [f64; 3],
    pub jitter_mm: [f64; 3],
    pub jitter_rad: [f64; 3],
    pub noise_seed: u64,
}

impl Camera {
    /// Opens the adapter and builds the GPU objects for the scene's camera.
    ///
    /// # Errors
    /// No adapter, or the device refused the pipeline.
    pub fn new(scene: &Scene, seed: u64) -> Result<Camera, RenderError> {
        let [w, h] = scene.camera.resolution;
        let adapter = gpu::open_adapter()?;
        let adapter_info = adapter.get_info();
        let on_processor = match std::env::var(RENDERER_VAR) {
            Ok(v) if v == "processor" => true,
            Ok(v) if v == "device" => false,
            Ok(v) if !v.is_empty() => return Err(RenderError::Renderer(v)),
            _ => adapter_info.device_type == wgpu::DeviceType::Cpu,
        };
        let gpu = if on_processor {
            None
        } else {
            Some(Gpu::with_adapter(adapter, w, h, scene.camera.msaa_samples)?)
        };
        Ok(Camera {
            gpu,
            adapter_info,
            spec: scene.camera.clone(),
            lights: scene.lights.clone(),
            randomization: scene.randomization.clone(),
            seed,
            frames_taken: 0,
            visuals: Vec::with_capacity(256),
            cubes: Vec::with_capacity(gpu::MAX_INSTANCES),
            cylinders: Vec::with_capacity(gpu::MAX_INSTANCES),
            batches: Vec::new(),
            outlines: Vec::new(),
            frames_in_parts: true,
            post: post::PostProcess::new(w, h, &scene.randomization),
            kept: None,
            raster: on_processor.then(raster::Raster::new),
        })
    }

    /// Who draws: the adapter, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)
    /// (Vulkan)", or "processor (adapter: …)".
    pub fn adapter_name(&self) -> String {
        let i = &self.adapter_info;
        let adapter = format!("{} ({:?})", i.name, i.backend);
        match self.raster {
            Some(_) => format!("processor (adapter: {adapter})"),
            None => adapter,
        }
    }

    /// Frames taken so far.
    pub fn frames_taken(&self) -> u64 {
        self.frames_taken
    }

    /// Starts the frame count afresh: the frames taken after this are
    /// those a new camera of the same scene and seed would take. The
    /// device, and what it has compiled, are kept.
    pub fn restart(&mut self) {
        self.frames_taken = 0;
        self.kept = None;
    }

    /// The random draws of frame `index` (a pure function of seed and index).
    pub fn draws(&self, index: u64) -> FrameDraws {
        let r = &self.randomization;
        let mut rng = Pcg64::seed_from_u64(self.seed ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let mut sym = |a: f64| {
            if a > 0.0 {
                rng.random_range(-a..=a)
            } else {
                0.0
            }
        };
        let light_gain = 1.0 + sym(r.light_intensity);
        let exposure = 1.0 + sym(r.exposure);
        let white_balance = [
            1.0 + sym(r.white_balance),
            1.0 + sym(r.white_balance),
            1.0 + sym(r.white_balance),
        ];
        let j = r.camera_jitter_mm;
        let jitter_mm = [sym(j), sym(j), sym(j)];
        let jd = r.camera_jitter_deg.to_radians();
        let jitter_rad = [sym(jd), sym(jd), sym(jd)];
        let noise_seed = rng.random();
        FrameDraws {
            light_gain,
            exposure,
            white_balance,
            jitter_mm,
            jitter_rad,
            noise_seed,
        }
    }

    /// The camera model of frame `index` (its jittered pose).
    pub fn model_for_frame(&self, index: u64) -> CameraModel {
        let d = self.draws(index);
        CameraModel::new(&self.spec, d.jitter_mm, d.jitter_rad)
    }

    /// Takes the next frame of the world.
    ///
    /// # Errors
    /// A device failure.
    pub fn capture(&mut self, world: &World) -> Result<RgbImage, RenderError> {
        let mut img = RgbImage::new(self.spec.resolution[0], self.spec.resolution[1]);
        self.capture_into(world, &mut img)?;
        Ok(img)
    }

    /// Takes the next frame into a reused image of the camera's size.
    ///
    /// # Errors
    /// A device failure.
    pub fn capture_into(&mut self, world: &World, out: &mut RgbImage) -> Result<(), RenderError> {
        let index = self.frames_taken;
        self.frames_taken += 1;
        let mut visuals = std::mem::take(&mut self.visuals);
        world.visuals_into(&mut visuals);
        let r = self.render_visuals(&visuals, index, out);
        self.visuals = visuals;
        r
    }

    /// Takes the next frame for watching (the person's move, the safety
    /// look). With `camera.incremental_watch` (the default) only what moved
    /// since the last watching frame is redrawn, at the camera's nominal
    /// pose and light; the kept frame is then resampled to this frame's
    /// jittered pose (the homography of the board plane: the jitter's
    /// rotation exactly, its sub-millimetre shift to within 0.05 px for
    /// anything on the board), given this frame's light gain, exposure and
    /// white balance, and the sensor's effects. Otherwise a full frame.
    ///
    /// # Errors
    /// A device failure.
    pub fn watch_into(&mut self, world: &World, out: &mut RgbImage) -> Result<(), RenderError> {
        if !self.spec.incremental_watch {
            return self.capture_into(world, out);
        }
        let index = self.frames_taken;
        self.frames_taken += 1;
        let mut visuals = std::mem::take(&mut self.visuals);
        world.visuals_into(&mut visuals);
        let r = self.watch_visuals(&visuals, index, out);
        self.visuals = visuals;
        r
    }

    /// [`Camera::watch_into`] of a list of visuals as frame `index`.
    fn watch_visuals(
        &mut self,
        visuals: &[Visual],
        index: u64,
        out: &mut RgbImage,
    ) -> Result<(), RenderError> {
        let (w, h) = (self.spec.resolution[0], self.spec.resolution[1]);
        let d = self.draws(index);
        let nominal = CameraModel::new(&self.spec, [0.0; 3], [0.0; 3]);
        let mut kept = self
            .kept
            .take()
            .unwrap_or_else(|| reuse::KeptFrame::new(w, h));
        // What moved is redrawn without anti-aliasing (its edges in motion,
        // as a camera's exposure would blur them anyway).
        let regions = kept.stale_regions(&nominal, visuals);
        if out.dimensions() != (w, h) {
            *out = RgbImage::new(w, h);
        }
        let jittered = CameraModel::new(&self.spec, d.jitter_mm, d.jitter_rad);
        let source = reuse::source_from_frame(&nominal, &jittered);
        let gains = Light::of(&d).gains();
        let (wu, hu) = (w as usize, h as usize);
        // On an error the kept frame is dropped: the next one starts afresh.
        match regions.as_deref() {
            // Nothing moved: the kept frame shows it already.
            Some([]) => reuse::develop(&kept.rgb, wu, hu, &source, gains, out.as_mut()),
            Some(regions) => {
                let redraw = self.begin_draw(
                    visuals,
                    &nominal,
                    Light::NOMINAL,
                    Target::Kept(Some(regions)),
                    &mut kept.rgb,
                )?;
                // The rows that read nothing being redrawn are developed
                // while the device draws; the rest once it has.
                let stale = reuse::rows_reading(&source, wu, hu, regions);
                reuse::develop_rows(&kept.rgb, wu, hu, &source, gains, out.as_mut(), &|y| {
                    !stale[y]
                });
                if let (Some(redraw), Some(gpu)) = (redraw, self.gpu.as_mut()) {
                    gpu.finish_redraw_kept(redraw, &mut kept.rgb)?;
                }
                reuse::develop_rows(&kept.rgb, wu, hu, &source, gains, out.as_mut(), &|y| {
                    stale[y]
                });
            }
            None => {
                self.draw(
                    visuals,
                    &nominal,
                    Light::NOMINAL,
                    Target::Kept(None),
                    &mut kept.rgb,
                )?;
                reuse::develop(&kept.rgb, wu, hu, &source, gains, out.as_mut());
            }
        }
        kept.visuals.clear();
        kept.visuals.extend_from_slice(visuals);
        self.kept = Some(kept);
        self.post.apply(out.as_mut(), d.noise_seed);
        Ok(())
    }

    /// Renders a list of visuals as frame `index`.
    pub fn render_visuals(
        &mut self,
        visuals: &[Visual],
        index: u64,
        out: &mut RgbImage,
    ) -> Result<(), RenderError> {
        let d = self.draws(index);
        let model = CameraModel::new(&self.spec, d.jitter_mm, d.jitter_rad);
        let (w, h) = (self.spec.resolution[0], self.spec.resolution[1]);
        if out.dimensions() != (w, h) {
            *out = RgbImage::new(w, h);
        }
        self.draw(visuals, &model, Light::of(&d), Target::Frame, out.as_mut())?;
        self.post.apply(out.as_mut(), d.noise_seed);
        Ok(())
    }

    /// Draws `visuals` seen by `model` in `light` into `target`, and
    /// writes what was drawn into `rgb` (sRGB, before the sensor's effects).
    fn draw(
        &mut self,
        visuals: &[Visual],
        model: &CameraModel,
        light: Light,
        target: Target<'_>,
        rgb: &mut [u8],
    ) -> Result<(), RenderError> {
        match (
            self.begin_draw(visuals, model, light, target, rgb)?,
            self.gpu.as_mut(),
        ) {
            (Some(redraw), Some(gpu)) => gpu.finish_redraw_kept(redraw, rgb),
            _ => Ok(()),
        }
    }

    /// [`Camera::draw`], except that regions of the kept frame are only
    /// submitted: the device draws them while the caller goes on, until
    /// [`gpu::Gpu::finish_redraw_kept`] writes them into `rgb`. Every other
    /// draw is done and written on return (`None`).
    fn begin_draw(
        &mut self,
        visuals: &[Visual],
        model: &CameraModel,
        light: Light,
        target: Target<'_>,
        rgb: &mut [u8],
    ) -> Result<Option<gpu::KeptRedraw>, RenderError> {
        self.cubes.clear();
        self.cylinders.clear();
        let l = &self.lights;
        let dir =
            nalgebra::Vector3::new(l.direction[0], l.direction[1], l.direction[2]).normalize();
        // The farthest visual (the table) usually fills the whole view with its
        // top face: then it is the clear colour, shaded as the shader would,
        // not a full-screen layer of samples every later surface overdraws.
        let (background, visuals) = match visuals.split_first() {
            Some((far, rest)) if fills_view(model, far) => {
                let n = far.pose.rotation * rapier3d::math::Vector::Z;
                let n = nalgebra::Vector3::new(n.x as f64, n.y as f64, n.z as f64);
                let diffuse = n.dot(&-dir).max(0.0) * l.intensity * light.gain;
                let shade = l.ambient * light.gain + diffuse;
                let c = |k: usize| {
                    srgb_to_linear(far.rgb[k] as f64 / 255.0)
                        * shade
                        * l.color[k]
                        * light.exposure
                        * light.white_balance[k]
                };
                ([c(0), c(1), c(2)], rest)
            }
            _ => ([0.0; 3], visuals),
        };
        let uniform = FrameUniform {
            view_proj: to_cols(&model.clip_from_board()),
            light: [
                dir.x as f32,
                dir.y as f32,
                dir.z as f32,
                (l.intensity * light.gain) as f32,
            ],
            tint: [
                (l.color[0] * light.exposure * light.white_balance[0]) as f32,
                (l.color[1] * light.exposure * light.white_balance[1]) as f32,
                (l.color[2] * light.exposure * light.white_balance[2]) as f32,
                (l.ambient * light.gain) as f32,
            ],
            background: [
                background[0] as f32,
                background[1] as f32,
                background[2] as f32,
                1.0,
            ],
        };
        // A whole frame is drawn in parts where only some of it shows more
        // than the background.
        let split = matches!(target, Target::Kept(Some(_)))
            || (matches!(target, Target::Frame) && self.frames_in_parts);
        if split {
            reuse::outlines_into(model, visuals, &mut self.outlines);
        }
        let parts = match target {
            Target::Frame if self.frames_in_parts => {
                reuse::content_regions(model, &self.outlines, gpu::MAX_PARTS)
            }
            _ => None,
        };
        // Front to back (last visuals are nearest: hand, arm, pieces, squares,
        // board, table), so early depth rejection saves most of the overdraw.
        // Each region of a kept frame, and each part of a whole frame, draws
        // only what can cover it: its own run of instances, one after
        // another's in the buffers.
        self.batches.clear();
        let regions = match (target, parts.as_deref()) {
            (Target::Kept(Some(regions)), _) | (Target::Frame, Some(regions)) => Some(regions),
            _ => None,
        };
        match regions {
            Some(regions) => {
                for r in regions {
                    let (cubes, cylinders) = (self.cubes.len(), self.cylinders.len());
                    for (v, o) in visuals.iter().zip(&self.outlines).rev() {
                        if reuse::covers(o, r) {
                            push_instance(v, &mut self.cubes, &mut self.cylinders);
                        }
                    }
                    self.batches.push(gpu::Batch {
                        region: *r,
                        cubes: cubes as u32..self.cubes.len() as u32,
                        cylinders: cylinders as u32..self.cylinders.len() as u32,
                    });
                }
            }
            None => {
                for v in visuals.iter().rev() {
                    push_instance(v, &mut self.cubes, &mut self.cylinders);
                }
            }
        }
        let list = gpu::DrawList {
            uniform: &uniform,
            cubes: &self.cubes,
            cylinders: &self.cylinders,
            background,
        };
        let (w, h) = (model.width, model.height);
        let samples = self.spec.msaa_samples;
        // The whole frame as one batch, where it is not drawn in batches.
        let whole = gpu::Batch {
            region: Region::whole(w, h),
            cubes: 0..list.cubes.len() as u32,
            cylinders: 0..list.cylinders.len() as u32,
        };
        let gpu = match (self.raster.as_mut(), self.gpu.as_mut()) {
            (Some(raster), _) => {
                match (target, parts) {
                    (Target::Frame, Some(_)) => {
                        raster.draw_frame(&list, &self.batches, w, h, samples, rgb)
                    }
                    (Target::Frame, None) | (Target::Kept(None), _) => {
                        raster.draw_frame(&list, &[whole], w, h, samples, rgb)
                    }
                    (Target::Kept(Some(_)), _) => raster.redraw(&list, &self.batches, w, h, rgb),
                }
                return Ok(None);
            }
            (None, Some(gpu)) => gpu,
            (None, None) => {
                return Err(RenderError::Device(
                    "the camera has neither a device nor the processor to draw".into(),
                ))
            }
        };
        match (target, parts) {
            (Target::Frame, Some(_)) => {
                let clip = model.clip_from_board();
                let parts: Vec<gpu::Part> = self
                    .batches
                    .iter()
                    .map(|b| gpu::Part {
                        batch: b.clone(),
                        uniform: FrameUniform {
                            view_proj: to_cols(&(part_from_frame(&b.region, w, h) * clip)),
                            ..uniform
                        },
                    })
                    .collect();
                gpu.draw_parts(list, &parts, rgb).map(|_| None)
            }
            (Target::Frame, None) => gpu.draw(list, rgb).map(|_| None),
            (Target::Kept(None), _) => gpu.redraw_kept(list, None, rgb).map(|_| None),
            (Target::Kept(Some(_)), _) => gpu.begin_redraw_kept(list, Some(&self.batches), rgb),
        }
    }

    /// Whether the camera's frames are drawn on the processor by its own
    /// rasterizer (the default where the adapter is a software rasterizer:
    /// the same frames up to rounding, several times faster) or by the
    /// graphics device (the default on a GPU); `MARINEBLUE_RENDERER`
    /// chooses as well. The kept frame of watching frames is drawn afresh
    /// at the next one.
    ///
    /// # Errors
    /// The device could not be opened (for `false`).
    pub fn render_on_processor(&mut self, on: bool) -> Result<(), RenderError> {
        if !on && self.gpu.is_none() {
            let [w, h] = self.spec.resolution;
            self.gpu = Some(Gpu::new(w, h, self.spec.msaa_samples)?);
        }
        self.raster = on.then(raster::Raster::new);
        self.kept = None;
        Ok(())
    }

    /// Whether whole frames are drawn in parts where only some of the
    /// frame shows more than the background (the default): the same
    /// frame, for less work on a software rasterizer. `false`: each is
    /// one draw of the whole frame.
    pub fn draw_frames_in_parts(&mut self, on: bool) {
        self.frames_in_parts = on;
    }
}

/// clip of a part ← clip of the whole frame: the projection that maps
/// `region` of a `width` × `height` frame onto a target of the region's
/// size.
fn part_from_frame(region: &Region, width: u32, height: u32) -> Matrix4<f64> {
    let (w, h) = (width as f64, height as f64);
    let (x0, y0) = (region.x as f64, region.y as f64);
    let (pw, ph) = (region.width as f64, region.height as f64);
    Matrix4::new(
        w / pw,
        0.0,
        0.0,
        (w - 2.0 * x0 - pw) / pw,
        0.0,
        h / ph,
        0.0,
        (ph - h + 2.0 * y0) / ph,
        0.0,
        0.0,
        1.0,
        0.0,
        0.0,
        0.0,
        0.0,
        1.0,
    )
}

/// Appends a visual's instance (board frame, mm) to its mesh's list.
fn push_instance(v: &Visual, cubes: &mut Vec<Instance>, cylinders: &mut Vec<Instance>) {
    let (scale, list) = match v.shape {
        VisualShape::Cuboid { half } => ([half.x, half.y, half.z], cubes),
        VisualShape::Cylinder {
            radius,
            half_height,
        } => ([radius, radius, half_height], cylinders),
    };
    let iso = board_from_visual_mm(v);
    let s_mm = scale.map(|s| s as f64 * 1e3);
    let m = iso.to_homogeneous()
        * Matrix4::new_nonuniform_scaling(&nalgebra::Vector3::new(s_mm[0], s_mm[1], s_mm[2]));
    list.push(Instance {
        model: to_cols(&m),
        color: [
            v.rgb[0] as f32 / 255.0,
            v.rgb[1] as f32 / 255.0,
            v.rgb[2] as f32 / 255.0,
            1.0,
        ],
        scale: [s_mm[0] as f32, s_mm[1] as f32, s_mm[2] as f32, 0.0],
    });
}

/// One frame's light: the lamp's gain, the exposure and the white balance.
/// Every shaded value is linear in each, so a frame drawn in
/// [`Light::NOMINAL`] takes another frame's light by [`Light::gains`].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Light {
    gain: f64,
    exposure: f64,
    white_balance: [f64; 3],
}

impl Light {
    const NOMINAL: Light = Light {
        gain: 1.0,
        exposure: 1.0,
        white_balance: [1.0; 3],
    };

    fn of(d: &FrameDraws) -> Light {
        Light {
            gain: d.light_gain,
            exposure: d.exposure,
            white_balance: d.white_balance,
        }
    }

    /// Linear-light factor of each channel relative to the nominal light.
    fn gains(&self) -> [f64; 3] {
        self.white_balance.map(|wb| self.gain * self.exposure * wb)
    }
}

/// Where a draw goes.
#[derive(Debug, Clone, Copy)]
enum Target<'a> {
    /// A whole frame of its own, anti-aliased.
    Frame,
    /// The kept frame of watching frames: whole (`None`, anti-aliased) or
    /// only these regions of it.
    Kept(Option<&'a [Region]>),
}

/// A visual's pose (metres, single precision, as the physics has it) in
/// millimetres, double precision.
fn board_from_visual_mm(v: &Visual) -> nalgebra::Isometry3<f64> {
    let t = v.pose.translation;
    let q = v.pose.rotation;
    nalgebra::Isometry3::from_parts(
        Translation3::new(t.x as f64 * 1e3, t.y as f64 * 1e3, t.z as f64 * 1e3),
        UnitQuaternion::from_quaternion(Quaternion::new(
            q.w as f64, q.x as f64, q.y as f64, q.z as f64,
        )),
    )
}

/// sRGB-encoded value → linear light (as the shader decodes albedos).
fn srgb_to_linear(c: f64) -> f64 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Whether a cuboid's top face is all the camera sees behind everything
/// else: every corner ray of the image meets that face from above. Nothing
/// lies beyond the farthest visual, so the face can stand in as the clear
/// colour.
fn fills_view(model: &CameraModel, v: &Visual) -> bool {
    let VisualShape::Cuboid { half } = v.shape else {
        return false;
    };
    let Some(inv) = model.clip_from_board().try_inverse() else {
        return false;
    };
    let local_from_board = board_from_visual_mm(v).inverse();
    let (hx, hy, hz) = (
        half.x as f64 * 1e3,
        half.y as f64 * 1e3,
        half.z as f64 * 1e3,
    );
    let unproject = |x: f64, y: f64, z: f64| {
        let p = inv * nalgebra::Vector4::new(x, y, z, 1.0);
        local_from_board * nalgebra::Point3::new(p.x / p.w, p.y / p.w, p.z / p.w)
    };
    [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
        .iter()
        .all(|&(x, y)| {
            let (near, far) = (unproject(x, y, 0.0), unproject(x, y, 1.0));
            let d = far - near;
            if near.z <= hz || d.z >= 0.0 {
                return false; // the face is not below the camera, seen from above
            }
            let s = (hz - near.z) / d.z;
            let p = near + d * s;
            // A pixel's margin inside the face's edges.
            p.x.abs() < hx - 2.0 && p.y.abs() < hy - 2.0
        })
}

fn to_cols(m: &Matrix4<f64>) -> [[f32; 4]; 4] {
    let mut out = [[0.0f32; 4]; 4];
    for (c, col) in out.iter_mut().enumerate() {
        for (r, v) in col.iter_mut().enumerate() {
            *v = m[(r, c)] as f32;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_part_sees_its_region_of_the_frame_at_its_own_origin() {
        let scene = Scene::default_scene();
        let model = CameraModel::new(&scene.camera, [0.3, -0.2, 0.1], [0.001, 0.0, -0.002]);
        let region = Region {
            x: 128,
            y: 64,
            width: 384,
            height: 352,
        };
        let clip = part_from_frame(&region, model.width, model.height) * model.clip_from_board();
        for p in [[0.0, 0.0, 0.0], [120.0, 90.0, 30.0], [-15.0, 250.0, 4.0]] {
            let [x, y] = model.project(p).unwrap();
            let c = clip * nalgebra::Vector4::new(p[0], p[1], p[2], 1.0);
            let (px, py) = (
                (c.x / c.w + 1.0) * 0.5 * region.width as f64,
                (1.0 - c.y / c.w) * 0.5 * region.height as f64,
            );
            assert!((px - (x - 128.0)).abs() < 1e-9, "{px} vs {x}");
            assert!((py - (y - 64.0)).abs() < 1e-9, "{py} vs {y}");
        }
    }
}
