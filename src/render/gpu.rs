//! The wgpu side of the camera: device, pipeline, buffers and targets, all
//! created once; each frame only writes the instance and uniform buffers,
//! draws, and reads the resolved image back.

use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

use super::mesh::{self, Vertex};
use super::RenderError;

const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Instance capacity per mesh (the default scene draws ≈ 80 boxes and 34
/// cylinders; a kept frame's regions may list one visual once each).
pub const MAX_INSTANCES: usize = 1024;

/// Bytes between the frame uniforms of the parts of one frame (the
/// alignment of a dynamic uniform offset).
const UNIFORM_SLOT: u64 = 256;
/// Most parts a whole frame is drawn in ([`Gpu::draw_parts`]).
pub const MAX_PARTS: usize = 6;
/// Part targets of this many sizes are kept.
const PART_SIZES_KEPT: usize = 8;

/// Per-instance data: model matrix (mm), albedo, scale.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct Instance {
    pub model: [[f32; 4]; 4],
    pub color: [f32; 4],
    pub scale: [f32; 4],
}

/// Per-frame uniforms.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct FrameUniform {
    pub view_proj: [[f32; 4]; 4],
    pub light: [f32; 4],
    pub tint: [f32; 4],
    /// rgb: the clear colour, linear light (what a region is cleared to).
    pub background: [f32; 4],
}

/// What one draw shows: the frame's uniforms, the instances of each mesh,
/// and the clear colour (linear light) behind them (`uniform.background`
/// holds it too).
pub struct DrawList<'a> {
    pub uniform: &'a FrameUniform,
    pub cubes: &'a [Instance],
    pub cylinders: &'a [Instance],
    pub background: [f64; 3],
}

/// A rectangle of the frame, pixels (x right, y down).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Region {
    pub x: u32,
    pub y: u32,
    pub width: u32,
    pub height: u32,
}

/// A region of the kept frame to redraw, and the runs of the instance
/// lists that can cover it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Batch {
    pub region: Region,
    pub cubes: std::ops::Range<u32>,
    pub cylinders: std::ops::Range<u32>,
}

/// A redraw of the kept frame on its way ([`Gpu::begin_redraw_kept`]).
pub struct KeptRedraw {
    done: std::sync::mpsc::Receiver<Result<(), wgpu::BufferAsyncError>>,
    layout: Vec<(Region, u64)>,
}

/// A part of a whole frame drawn on its own ([`Gpu::draw_parts`]): its
/// region, what can cover it, and the frame's uniforms with the
/// projection that maps that region onto a target of the region's size.
#[derive(Debug, Clone)]
pub struct Part {
    pub batch: Batch,
    pub uniform: FrameUniform,
}

/// The render targets of one size: multisampled colour, resolve, depth and
/// the readback buffer.
struct Targets {
    msaa_view: Option<wgpu::TextureView>,
    resolve: wgpu::Texture,
    resolve_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    readback: wgpu::Buffer,
}

/// GPU objects of the camera.
pub struct Gpu {
    device: wgpu::Device,
    queue: wgpu::Queue,
    pipeline: wgpu::RenderPipeline,
    /// The pipeline of one sample per pixel, where `pipeline` has several.
    single_sample: Option<wgpu::RenderPipeline>,
    uniform: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    cube: (wgpu::Buffer, u32),
    cylinder: (wgpu::Buffer, u32),
    cube_instances: wgpu::Buffer,
    cylinder_instances: wgpu::Buffer,
    /// Clears a region to the background (the clear colour of a pass).
    fill: wgpu::RenderPipeline,
    /// The whole frame's targets.
    full: Targets,
    /// The kept frame of watching frames.
    kept: KeptTarget,
    /// Targets of the parts of whole frames, by size, the latest used last.
    parts: Vec<((u32, u32), Targets)>,
    samples: u32,
    width: u32,
    height: u32,
}

/// Runs `f` with the process's standard error sent to /dev/null, unless
/// verbose: the graphics stack's C libraries print start-up chatter there
/// (libwayland's "XDG_RUNTIME_DIR is invalid or not set" on a headless
/// machine) that reads as an error to a newcomer. Errors that matter come
/// back as values and are reported by the caller.
fn quietly<T>(f: impl FnOnce() -> T) -> T {
    if super::verbose() {
        return f();
    }
    // One thread at a time: fd 2 is the process's, and two threads saving
    // and restoring it in turn would leave it pointing at /dev/null.
    static STDERR: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one = STDERR.lock().unwrap_or_else(|e| e.into_inner());
    // SAFETY: dup/open/dup2/close on the process's own descriptors; fd 2 is
    // restored before returning, and every descriptor opened here is closed.
    unsafe {
        let saved = libc::dup(2);
        let null = libc::open(c"/dev/null".as_ptr(), libc::O_WRONLY);
        if saved < 0 || null < 0 {
            if saved >= 0 {
                libc::close(saved);
            }
            if null >= 0 {
                libc::close(null);
            }
            return f();
        }
        libc::dup2(null, 2);
        libc::close(null);
        let r = f();
        libc::dup2(saved, 2);
        libc::close(saved);
        r
    }
}

/// The adapter: `WGPU_BACKEND` / `WGPU_ADAPTER_NAME` when set; otherwise the
/// primary backends (Vulkan, Metal, DX12) first and GL only when they offer none.
pub fn open_adapter() -> Result<wgpu::Adapter, RenderError> {
    quietly(open_adapter_loudly)
}

fn open_adapter_loudly() -> Result<wgpu::Adapter, RenderError> {
    let explicit = std::env::var_os("WGPU_BACKEND").is_some();
    let attempts: &[Option<wgpu::Backends>] = if explicit {
        &[None]
    } else {
        &[Some(wgpu::Backends::PRIMARY), Some(wgpu::Backends::GL)]
    };
    let mut last = String::from("no backend tried");
    for backends in attempts {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        if let Some(b) = backends {
            desc.backends = *b;
        }
        let instance = wgpu::Instance::new(desc);
        // WGPU_ADAPTER_NAME chosen here: wgpu's own helper panics when no
        // adapter has that name.
        if let Some(want) = std::env::var("WGPU_ADAPTER_NAME")
            .ok()
            .filter(|w| !w.is_empty())
        {
            let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
            let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
            match adapters.into_iter().find(|a| {
                a.get_info()
                    .name
                    .to_lowercase()
                    .contains(&want.to_lowercase())
            }) {
                Some(a) => return Ok(a),
                None => {
                    last = format!(
                        "WGPU_ADAPTER_NAME={want:?} matches no adapter (found: {})",
                        if names.is_empty() {
                            "none".to_string()
                        } else {
                            names.join(", ")
                        }
                    );
                    continue;
                }
            }
        }
        match pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default()))
        {
            Ok(a) => return Ok(a),
            Err(e) => last = e.to_string(),
        }
    }
    Err(RenderError::NoAdapter(last))
}

impl Gpu {
    /// Opens an adapter (honouring `WGPU_BACKEND`, `WGPU_ADAPTER_NAME`) and builds everything.
    pub fn new(width: u32, height: u32, samples: u32) -> Result<Gpu, RenderError> {
        Gpu::with_adapter(open_adapter()?, width, height, samples)
    }

    /// [`Gpu::new`] on an adapter already open.
    pub fn with_adapter(
        adapter: wgpu::Adapter,
        width: u32,
        height: u32,
        samples: u32,
    ) -> Result<Gpu, RenderError> {
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("marineblue camera"),
            required_features: wgpu::Features::empty(),
            required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::MemoryUsage,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;

        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("scene.wgsl"),
            source: wgpu::ShaderSource::Wgsl(
                include_str!("../../assets/shaders/scene.wgsl").into(),
            ),
        });
        let uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("frame uniforms"),
            size: UNIFORM_SLOT * (1 + MAX_PARTS as u64),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bgl = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("frame"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: true,
                    min_binding_size: wgpu::BufferSize::new(
                        std::mem::size_of::<FrameUniform>() as u64
                    ),
                },
                count: None,
            }],
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("frame"),
            layout: &bgl,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &uniform,
                    offset: 0,
                    size: wgpu::BufferSize::new(std::mem::size_of::<FrameUniform>() as u64),
                }),
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("scene"),
            bind_group_layouts: &[Some(&bgl)],
            immediate_size: 0,
        });
        let vertex_attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];
        let instance_attrs = wgpu::vertex_attr_array![2 => Float32x4, 3 => Float32x4, 4 => Float32x4, 5 => Float32x4, 6 => Float32x4, 7 => Float32x4];
        let color_target = [Some(wgpu::ColorTargetState {
            format: COLOR_FORMAT,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        })];
        let pipeline = |samples: u32| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("scene"),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &[
                        Some(wgpu::VertexBufferLayout {
                            array_stride: std::mem::size_of::<Vertex>() as u64,
                            step_mode: wgpu::VertexStepMode::Vertex,
                            attributes: &vertex_attrs,
                        }),
                        Some(wgpu::VertexBufferLayout {
                            array_stride: std::mem::size_of::<Instance>() as u64,
                            step_mode: wgpu::VertexStepMode::Instance,
                            attributes: &instance_attrs,
                        }),
                    ],
                },
                primitive: wgpu::PrimitiveState {
                    cull_mode: Some(wgpu::Face::Back),
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(wgpu::CompareFunction::Less),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState {
                    count: samples,
                    ..Default::default()
                },
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some("fs_main"),
                    compilation_options: Default::default(),
                    targets: &color_target,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        // Partial redraws of watching frames are drawn without multisampling.
        let single_sample = (samples > 1).then(|| pipeline(1));
        let pipeline = pipeline(samples);
        let fill = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("fill"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_fill"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: Default::default(),
            // Depth too is reset in the region (regions may overlap).
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Always),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_fill"),
                compilation_options: Default::default(),
                targets: &color_target,
            }),
            multiview_mask: None,
            cache: None,
        });
        let mesh_buffer = |label: &str, v: &[Vertex]| {
            (
                device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some(label),
                    contents: bytemuck::cast_slice(v),
                    usage: wgpu::BufferUsages::VERTEX,
                }),
                v.len() as u32,
            )
        };
        let cube = mesh_buffer("cube", &mesh::cube());
        let cylinder = mesh_buffer("cylinder", &mesh::cylinder());
        let instances = |label: &str| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: (MAX_INSTANCES * std::mem::size_of::<Instance>()) as u64,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let cube_instances = instances("cube instances");
        let cylinder_instances = instances("cylinder instances");
        let full = Targets::new(&device, width, height, samples);
        let kept = KeptTarget::new(&device, width, height);
        Ok(Gpu {
            device,
            queue,
            pipeline,
            single_sample,
            uniform,
            bind_group,
            cube,
            cylinder,
            cube_instances,
            cylinder_instances,
            fill,
            full,
            kept,
            parts: Vec::new(),
            samples,
            width,
            height,
        })
    }

    /// Draws a whole frame (anti-aliased where the camera has more than one
    /// sample per pixel) and writes it into `rgb` (width × height × 3).
    pub fn draw(&mut self, list: DrawList<'_>, rgb: &mut [u8]) -> Result<(), RenderError> {
        self.upload(&list, rgb)?;
        let mut enc = self.device.create_command_encoder(&Default::default());
        let (view, resolve) = match &self.full.msaa_view {
            Some(msaa) => (msaa, Some(&self.full.resolve_view)),
            None => (&self.full.resolve_view, None),
        };
        self.scene_pass(&mut enc, &list, view, resolve, &self.full.depth_view, None);
        self.read_whole_frame(enc, rgb)
    }

    /// Draws a whole frame in parts and writes it into `rgb` (width ×
    /// height × 3): the frame is cleared to the background, and each part
    /// is drawn (anti-aliased) into targets of its own size, with its own
    /// projection and instances, and copied into place. Where nothing but
    /// the background shows, the multisampled targets are neither cleared
    /// nor resolved: that is where a whole frame's time goes on a software
    /// rasterizer. Parts must cover every pixel anything but the
    /// background can cover.
    pub fn draw_parts(
        &mut self,
        list: DrawList<'_>,
        parts: &[Part],
        rgb: &mut [u8],
    ) -> Result<(), RenderError> {
        if parts.len() > MAX_PARTS {
            return Err(RenderError::Device(format!(
                "{} parts of a frame, at most {MAX_PARTS}",
                parts.len()
            )));
        }
        for p in parts {
            self.check_batch(&p.batch, &list)?;
        }
        self.upload(&list, rgb)?;
        for (k, p) in parts.iter().enumerate() {
            self.queue.write_buffer(
                &self.uniform,
                UNIFORM_SLOT * (1 + k as u64),
                bytemuck::bytes_of(&p.uniform),
            );
        }
        for p in parts {
            let size = (p.batch.region.width, p.batch.region.height);
            match self.parts.iter().position(|(s, _)| *s == size) {
                Some(i) => {
                    let t = self.parts.remove(i);
                    self.parts.push(t);
                }
                None => {
                    if self.parts.len() >= PART_SIZES_KEPT {
                        self.parts.remove(0);
                    }
                    let t = Targets::new(&self.device, size.0, size.1, self.samples);
                    self.parts.push((size, t));
                }
            }
        }
        let mut enc = self.device.create_command_encoder(&Default::default());
        let [r, g, b] = list.background;
        // The background: one sample per pixel, nothing drawn.
        drop(enc.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("background"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &self.full.resolve_view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color { r, g, b, a: 1.0 }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        }));
        for (k, p) in parts.iter().enumerate() {
            let size = (p.batch.region.width, p.batch.region.height);
            let Some((_, t)) = self.parts.iter().find(|(s, _)| *s == size) else {
                continue;
            };
            let (view, resolve) = match &t.msaa_view {
                Some(msaa) => (msaa, Some(&t.resolve_view)),
                None => (&t.resolve_view, None),
            };
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("part"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view,
                    depth_slice: None,
                    resolve_target: resolve,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color { r, g, b, a: 1.0 }),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &t.depth_view,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Store,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(
                0,
                &self.bind_group,
                &[(UNIFORM_SLOT * (1 + k as u64)) as u32],
            );
            self.draw_instances(
                &mut pass,
                &self.pipeline,
                p.batch.cylinders.clone(),
                p.batch.cubes.clone(),
            );
            drop(pass);
            let r = &p.batch.region;
            enc.copy_texture_to_texture(
                t.resolve.as_image_copy(),
                r.of(&self.full.resolve),
                r.extent(),
            );
        }
        self.read_whole_frame(enc, rgb)
    }

    /// Redraws the kept frame of watching frames, which stays on the device
    /// between calls, and writes what was drawn into `rgb` (the kept
    /// frame's pixels, width × height × 3). `None`: the whole frame,
    /// anti-aliased. `Some(batches)`: only their regions, each cleared to
    /// the background and drawn from its own runs of the instance lists in
    /// one sample per pixel, all in one pass; the rest of the kept frame,
    /// and of `rgb`, is left as it was.
    pub fn redraw_kept(
        &mut self,
        list: DrawList<'_>,
        batches: Option<&[Batch]>,
        rgb: &mut [u8],
    ) -> Result<(), RenderError> {
        match self.begin_redraw_kept(list, batches, rgb)? {
            Some(redraw) => self.finish_redraw_kept(redraw, rgb),
            None => Ok(()),
        }
    }

    /// [`Gpu::redraw_kept`] up to the draw's submission: the device draws
    /// while the caller goes on, until [`Gpu::finish_redraw_kept`] writes
    /// what was drawn into `rgb`. `None`: nothing to draw.
    pub fn begin_redraw_kept(
        &mut self,
        list: DrawList<'_>,
        batches: Option<&[Batch]>,
        rgb: &[u8],
    ) -> Result<Option<KeptRedraw>, RenderError> {
        if batches.is_some_and(|b| b.is_empty()) {
            return Ok(None);
        }
        for b in batches.unwrap_or_default() {
            self.check_batch(b, &list)?;
        }
        self.upload(&list, rgb)?;
        let whole = [Region::whole(self.width, self.height)];
        let mut enc = self.device.create_command_encoder(&Default::default());
        let kept = &self.kept;
        let regions: Vec<Region>;
        let copied: &[Region] = match batches {
            None => {
                let (view, resolve, depth) = match &self.full.msaa_view {
                    Some(msaa) => (msaa, Some(&kept.view), &self.full.depth_view),
                    None => (&kept.view, None, &kept.depth_view),
                };
                self.scene_pass(&mut enc, &list, view, resolve, depth, None);
                &whole
            }
            Some(batches) => {
                self.scene_pass(
                    &mut enc,
                    &list,
                    &kept.view,
                    None,
                    &kept.depth_view,
                    Some(batches),
                );
                regions = batches.iter().map(|b| b.region).collect();
                // Copied region by region while they fit the buffer.
                let bytes: u64 = regions
                    .iter()
                    .map(|r| readback_bytes(r.width, r.height))
                    .sum();
                if bytes <= kept.readback.size() {
                    &regions
                } else {
                    &whole
                }
            }
        };
        let layout = copy_regions(&mut enc, &kept.texture, &kept.readback, copied);
        let done = self.submit_for_reading(enc, &kept.readback, &layout);
        Ok(Some(KeptRedraw { done, layout }))
    }

    /// Waits for a redraw of the kept frame and writes it into `rgb`.
    pub fn finish_redraw_kept(
        &mut self,
        redraw: KeptRedraw,
        rgb: &mut [u8],
    ) -> Result<(), RenderError> {
        self.read(redraw.done, &self.kept.readback, &redraw.layout, rgb)
    }

    /// Checks that a batch's region lies in the frame and its runs in the
    /// list's instances.
    fn check_batch(&self, b: &Batch, list: &DrawList<'_>) -> Result<(), RenderError> {
        let r = &b.region;
        let fits = r.width > 0
            && r.height > 0
            && r.x.checked_add(r.width).is_some_and(|x| x <= self.width)
            && r.y.checked_add(r.height).is_some_and(|y| y <= self.height)
            && b.cubes.start <= b.cubes.end
            && b.cubes.end as usize <= list.cubes.len()
            && b.cylinders.start <= b.cylinders.end
            && b.cylinders.end as usize <= list.cylinders.len();
        if fits {
            return Ok(());
        }
        Err(RenderError::Device(format!(
            "region {b:?} does not fit a {}×{} frame and its {} boxes and {} cylinders",
            self.width,
            self.height,
            list.cubes.len(),
            list.cylinders.len()
        )))
    }

    /// Copies the whole frame's target into its readback buffer, submits
    /// `enc` and writes the frame into `rgb`.
    fn read_whole_frame(
        &self,
        mut enc: wgpu::CommandEncoder,
        rgb: &mut [u8],
    ) -> Result<(), RenderError> {
        let whole = [Region::whole(self.width, self.height)];
        let layout = copy_regions(&mut enc, &self.full.resolve, &self.full.readback, &whole);
        self.submit_and_read(enc, &self.full.readback, &layout, rgb)
    }

    /// Checks the list against the buffers and writes it to the device.
    fn upload(&self, list: &DrawList<'_>, rgb: &[u8]) -> Result<(), RenderError> {
        if list.cubes.len() > MAX_INSTANCES || list.cylinders.len() > MAX_INSTANCES {
            return Err(RenderError::TooManyObjects(
                list.cubes.len().max(list.cylinders.len()),
            ));
        }
        if rgb.len() != (self.width * self.height * 3) as usize {
            return Err(RenderError::Device(format!(
                "an image of {} bytes for a {}×{} frame",
                rgb.len(),
                self.width,
                self.height
            )));
        }
        self.queue
            .write_buffer(&self.uniform, 0, bytemuck::bytes_of(list.uniform));
        self.queue
            .write_buffer(&self.cube_instances, 0, bytemuck::cast_slice(list.cubes));
        self.queue.write_buffer(
            &self.cylinder_instances,
            0,
            bytemuck::cast_slice(list.cylinders),
        );
        Ok(())
    }

    /// One render pass of the scene into `view` (resolved into `resolve`
    /// when given). With `batches`, colour is loaded and only their regions
    /// are cleared to the background and drawn (scissored, one sample, each
    /// from its own instances); otherwise the whole target is.
    fn scene_pass(
        &self,
        enc: &mut wgpu::CommandEncoder,
        list: &DrawList<'_>,
        view: &wgpu::TextureView,
        resolve: Option<&wgpu::TextureView>,
        depth: &wgpu::TextureView,
        batches: Option<&[Batch]>,
    ) {
        let [r, g, b] = list.background;
        // Regions are cleared by the fill, colour and depth: the rest of the
        // targets is left untouched.
        let (load, load_depth) = match batches {
            Some(_) => (wgpu::LoadOp::Load, wgpu::LoadOp::Load),
            None => (
                wgpu::LoadOp::Clear(wgpu::Color { r, g, b, a: 1.0 }),
                wgpu::LoadOp::Clear(1.0),
            ),
        };
        let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("scene"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: resolve,
                ops: wgpu::Operations {
                    load,
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: depth,
                depth_ops: Some(wgpu::Operations {
                    load: load_depth,
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_bind_group(0, &self.bind_group, &[0]);
        match batches {
            None => self.draw_instances(
                &mut pass,
                &self.pipeline,
                0..list.cylinders.len() as u32,
                0..list.cubes.len() as u32,
            ),
            Some(batches) => {
                let single = self.single_sample.as_ref().unwrap_or(&self.pipeline);
                for b in batches {
                    let r = &b.region;
                    pass.set_scissor_rect(r.x, r.y, r.width, r.height);
                    pass.set_pipeline(&self.fill);
                    pass.draw(0..3, 0..1);
                    self.draw_instances(&mut pass, single, b.cylinders.clone(), b.cubes.clone());
                }
            }
        }
    }

    /// Draws runs of the instance lists with `pipeline`: pieces first, as
    /// they are nearest the camera.
    fn draw_instances(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        pipeline: &wgpu::RenderPipeline,
        cylinders: std::ops::Range<u32>,
        cubes: std::ops::Range<u32>,
    ) {
        pass.set_pipeline(pipeline);
        pass.set_vertex_buffer(0, self.cylinder.0.slice(..));
        pass.set_vertex_buffer(1, self.cylinder_instances.slice(..));
        pass.draw(0..self.cylinder.1, cylinders);
        pass.set_vertex_buffer(0, self.cube.0.slice(..));
        pass.set_vertex_buffer(1, self.cube_instances.slice(..));
        pass.draw(0..self.cube.1, cubes);
    }

    /// Submits `enc`, waits for it, and writes the regions `layout` says
    /// were copied to `readback` into `rgb`.
    fn submit_and_read(
        &self,
        enc: wgpu::CommandEncoder,
        readback: &wgpu::Buffer,
        layout: &[(Region, u64)],
        rgb: &mut [u8],
    ) -> Result<(), RenderError> {
        let rx = self.submit_for_reading(enc, readback, layout);
        self.read(rx, readback, layout, rgb)
    }

    /// Submits `enc` and asks for the regions `layout` says it copies to
    /// `readback`; the device works on while the caller does.
    fn submit_for_reading(
        &self,
        enc: wgpu::CommandEncoder,
        readback: &wgpu::Buffer,
        layout: &[(Region, u64)],
    ) -> std::sync::mpsc::Receiver<Result<(), wgpu::BufferAsyncError>> {
        self.queue.submit([enc.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        readback
            .slice(..readback_end(layout))
            .map_async(wgpu::MapMode::Read, move |r| {
                let _ = tx.send(r);
            });
        rx
    }

    /// Waits for what [`Gpu::submit_for_reading`] asked for and writes its
    /// regions into `rgb`.
    fn read(
        &self,
        rx: std::sync::mpsc::Receiver<Result<(), wgpu::BufferAsyncError>>,
        readback: &wgpu::Buffer,
        layout: &[(Region, u64)],
        rgb: &mut [u8],
    ) -> Result<(), RenderError> {
        let slice = readback.slice(..readback_end(layout));
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Device(e.to_string()))?;
        rx.recv()
            .map_err(|e| RenderError::Device(e.to_string()))?
            .map_err(|e| RenderError::Device(e.to_string()))?;
        {
            let data = slice
                .get_mapped_range()
                .map_err(|e| RenderError::Device(e.to_string()))?;
            let frame_row = self.width as usize * 3;
            for (region, at) in layout {
                let padded = padded_row(region.width) as usize;
                let bytes = &data
                    [*at as usize..(at + readback_bytes(region.width, region.height)) as usize];
                for (y, row) in bytes.chunks_exact(padded).enumerate() {
                    let start = (region.y as usize + y) * frame_row + region.x as usize * 3;
                    let out = &mut rgb[start..start + region.width as usize * 3];
                    for (o, px) in out.chunks_exact_mut(3).zip(row.chunks_exact(4)) {
                        o.copy_from_slice(&px[..3]);
                    }
                }
            }
        }
        readback.unmap();
        Ok(())
    }
}

/// Where the last region of `layout` ends in its readback buffer.
fn readback_end(layout: &[(Region, u64)]) -> u64 {
    layout
        .last()
        .map_or(0, |(r, at)| at + readback_bytes(r.width, r.height))
}

/// Bytes a row of `width` pixels takes in a readback buffer.
fn padded_row(width: u32) -> u32 {
    (width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT
}

/// Bytes a region takes in a readback buffer.
fn readback_bytes(width: u32, height: u32) -> u64 {
    u64::from(padded_row(width)) * u64::from(height)
}

/// Copies each region of `texture` into `buffer`, one after another;
/// returns each region with where its rows start.
fn copy_regions(
    enc: &mut wgpu::CommandEncoder,
    texture: &wgpu::Texture,
    buffer: &wgpu::Buffer,
    regions: &[Region],
) -> Vec<(Region, u64)> {
    let mut at = 0;
    let mut layout = Vec::with_capacity(regions.len());
    for r in regions {
        enc.copy_texture_to_buffer(
            r.of(texture),
            wgpu::TexelCopyBufferInfo {
                buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: at,
                    bytes_per_row: Some(padded_row(r.width)),
                    rows_per_image: Some(r.height),
                },
            },
            r.extent(),
        );
        layout.push((*r, at));
        at += readback_bytes(r.width, r.height);
    }
    layout
}

impl Region {
    /// The whole of a `width` × `height` frame.
    pub fn whole(width: u32, height: u32) -> Region {
        Region {
            x: 0,
            y: 0,
            width,
            height,
        }
    }

    /// The region of `texture`, as a copy's source or destination.
    fn of(self, texture: &wgpu::Texture) -> wgpu::TexelCopyTextureInfo<'_> {
        wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: 0,
            origin: wgpu::Origin3d {
                x: self.x,
                y: self.y,
                z: 0,
            },
            aspect: wgpu::TextureAspect::All,
        }
    }

    /// The region's size, as a copy's extent.
    fn extent(self) -> wgpu::Extent3d {
        wgpu::Extent3d {
            width: self.width,
            height: self.height,
            depth_or_array_layers: 1,
        }
    }
}

/// The kept frame of watching frames on the device: one sample per pixel
/// at the frame's size, with its depth and a readback buffer of twice the
/// frame (regions' rows are padded).
struct KeptTarget {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    readback: wgpu::Buffer,
}

impl KeptTarget {
    fn new(device: &wgpu::Device, width: u32, height: u32) -> KeptTarget {
        let t = Targets::new(device, width, height, 1);
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("kept readback"),
            size: 2 * readback_bytes(width, height),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        KeptTarget {
            texture: t.resolve,
            view: t.resolve_view,
            depth_view: t.depth_view,
            readback,
        }
    }
}

impl Targets {
    fn new(device: &wgpu::Device, width: u32, height: u32, samples: u32) -> Targets {
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let texture = |label: &str, format, samples, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let resolve = texture(
            "frame",
            COLOR_FORMAT,
            1,
            wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::COPY_SRC
                | wgpu::TextureUsages::COPY_DST,
        );
        let resolve_view = resolve.create_view(&Default::default());
        let msaa_view = (samples > 1).then(|| {
            texture(
                "frame msaa",
                COLOR_FORMAT,
                samples,
                wgpu::TextureUsages::RENDER_ATTACHMENT,
            )
            .create_view(&Default::default())
        });
        let depth_view = texture(
            "depth",
            DEPTH_FORMAT,
            samples,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        )
        .create_view(&Default::default());
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: readback_bytes(width, height),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Targets {
            msaa_view,
            resolve,
            resolve_view,
            depth_view,
            readback,
        }
    }
}
