//! The 3D viewport: the merged density of the shown frame, ray-marched on the GPU by
//! `assets/viewport.wgsl` inside an egui paint callback; an orbit camera; overlays of the
//! domain box and SPH particles coloured by speed; the obstacles drawn as surfaces
//! sphere-traced from their sampled distance (`live::SolidSurface`), where they are at
//! the frame. Without a wgpu adapter the CPU renderer's image of the frame is shown
//! instead.

use crate::live::FrameView;
use crate::render::{self, RenderParams};
use crate::sim::channels::Channel;
use eframe::egui::{self, Color32, Pos2, Rect, Sense, Stroke};
use eframe::egui_wgpu::{self, CallbackTrait, wgpu};
use glam::{Mat4, Vec3, Vec4};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, channel};

/// Orbit camera around a target point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub target: Vec3,
    /// Radians around +y.
    pub yaw: f32,
    /// Radians above the horizon.
    pub pitch: f32,
    pub distance: f32,
    pub fov_deg: f32,
}

impl Camera {
    /// Frames a domain box from the front, a little above.
    pub fn fit(min: Vec3, max: Vec3) -> Self {
        let size = (max - min).length();
        Self {
            target: (min + max) * 0.5,
            yaw: 0.0,
            pitch: 0.15,
            distance: size * 1.25,
            fov_deg: 40.0,
        }
    }

    pub fn eye(&self) -> Vec3 {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        self.target + Vec3::new(sy * cp, sp, cy * cp) * self.distance
    }

    pub fn view_proj(&self, aspect: f32) -> Mat4 {
        let near = (self.distance * 0.01).max(1e-4);
        // wgpu's clip space: y up, depth 0..1 (glam's "directx" convention)
        let proj = glam::camera::rh::proj::directx::perspective(
            self.fov_deg.to_radians(),
            aspect,
            near,
            near * 1e4,
        );
        proj * glam::camera::rh::view::look_at_mat4(self.eye(), self.target, Vec3::Y)
    }

    /// Drag to orbit, right/middle drag to pan, scroll to zoom.
    pub fn handle(&mut self, resp: &egui::Response, ui: &egui::Ui) {
        let d = resp.drag_delta();
        if resp.dragged_by(egui::PointerButton::Primary) {
            self.yaw -= d.x * 0.01;
            self.pitch = (self.pitch + d.y * 0.01).clamp(-1.5, 1.5);
        } else if resp.dragged_by(egui::PointerButton::Secondary)
            || resp.dragged_by(egui::PointerButton::Middle)
        {
            let eye = self.eye();
            let fwd = (self.target - eye).normalize_or_zero();
            let right = fwd.cross(Vec3::Y).normalize_or_zero();
            let up = right.cross(fwd);
            let k = self.distance * 0.0015;
            self.target += (-right * d.x + up * d.y) * k;
        }
        if resp.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.distance = (self.distance * (-scroll * 0.002).exp()).max(1e-3);
            }
        }
    }
}

/// What to draw over the volume.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Overlays {
    pub particles: bool,
    pub solids: bool,
    pub domain: bool,
}

impl Default for Overlays {
    fn default() -> Self {
        Self {
            particles: true,
            solids: true,
            domain: true,
        }
    }
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Uniforms {
    inv_view_proj: [[f32; 4]; 4],
    camera: [f32; 4],
    box_min: [f32; 4],
    box_max: [f32; 4],
    dims: [f32; 4],
    shading: [f32; 4],
    light_dir: [f32; 4],
    smoke_color: [f32; 4],
    /// The key light's radiance; the sky's (`render::LightTerms`).
    light_color: [f32; 4],
    ambient: [f32; 4],
    sky_top: [f32; 4],
    sky_bottom: [f32; 4],
    rect: [f32; 4],
    /// Soot's scattering albedo per colour (the render node's soot_color); w: 1 where the
    /// frame has soot.
    soot_color: [f32; 4],
    /// x: flame radiance scale (0: no fire), y: BB_STEPS, z: kelvin per step, w: ambient K
    fire: [f32; 4],
    /// The flame's table (`render::FlameTable`) every `fire.z` kelvin from 0 K: the
    /// blackbody chromaticity (luminance 1) in xyz, the log of its luminance relative to
    /// 2,000 K in w.
    /// The obstacles' distance samples: the corner of the first cell (w: their spacing),
    /// the far corner (w: 1 where there are surfaces to draw).
    solid_min: [f32; 4],
    solid_max: [f32; 4],
    /// The sky-light volume's min corner (w: its cell size).
    sky_min: [f32; 4],
    /// x: the surfaces' albedo; y: 1 where there is a sky-light volume.
    extra: [f32; 4],
    /// The flame's point light (`render::flame_point_light`): where it is (w: the least
    /// squared distance its 1/d² is taken at), its radiant intensity at unit flame
    /// scale (w: the look's scale × flame_light × the phase's normalisation; 0: off).
    flame_point: [f32; 4],
    flame_rad: [f32; 4],
    /// The render node's fill light (`render::fill_light`): toward it (w: 1 where on),
    /// its radiance (the shader applies the phase's normalisation `shading.z` in the gas
    /// and the surfaces' `shading.w` on them, as for the key light).
    fill_dir: [f32; 4],
    fill_rad: [f32; 4],
    /// Its point light (`render::point_light`): where it is (w: the least squared
    /// distance its 1/d² is taken at, a cell's), its irradiance at 1 m (w: 1 where on).
    point_at: [f32; 4],
    point_rad: [f32; 4],
    blackbody: [[f32; 4]; BB_ENTRIES],
}

/// Entries of the viewport's flame table and their spacing (0..12000 K).
const BB_ENTRIES: usize = crate::render::GPU_TABLE_ENTRIES;
const BB_STEP_K: f32 = crate::render::GPU_TABLE_STEP_K;

/// GPU objects kept in egui-wgpu's callback resources.
struct Gpu {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    uniforms: wgpu::Buffer,
    volume: Option<VolumeTextures>,
    solid: Option<SolidTexture>,
    sky: Option<SkyTexture>,
    bind: Option<wgpu::BindGroup>,
    format: wgpu::TextureFormat,
    blit: wgpu::RenderPipeline,
    blit_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    /// The ray-marched image, its size, and what it shows.
    image: Option<(wgpu::Texture, [u32; 2])>,
    blit_bind: Option<wgpu::BindGroup>,
    shown: Option<Vec<u32>>,
}

/// The shown frame on the GPU.
struct VolumeTextures {
    density: wgpu::Texture,
    /// Temperature, flame and soot (Rgba32Float), or one texel where the graph does not
    /// burn.
    fire: wgpu::Texture,
    has_fire: bool,
    views: [wgpu::TextureView; 2],
    size: [u32; 3],
    /// The frame key whose density is loaded.
    key: Option<u64>,
}

/// The sky's light through the smoke on the GPU (`render::SkyLight`, R32Float; one
/// texel of 1 without an ambient).
struct SkyTexture {
    tex: wgpu::Texture,
    view: wgpu::TextureView,
    dims: [u32; 3],
    key: SkyKey,
    /// The uniforms' `sky_min`; whether there is a volume (else one texel of 1).
    min: [f32; 4],
    present: bool,
}

/// The obstacles' distance samples on the GPU (R32Float; one far-away texel without
/// obstacles).
struct SolidTexture {
    view: wgpu::TextureView,
    /// The surface loaded (its `Arc` address: one per pose; 0 for none).
    id: usize,
}

fn pipeline(
    device: &wgpu::Device,
    label: &str,
    source: &str,
    layout: &wgpu::BindGroupLayout,
    format: wgpu::TextureFormat,
) -> wgpu::RenderPipeline {
    let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: &[Some(layout)],
        immediate_size: 0,
    });
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(label),
        layout: Some(&pl),
        vertex: wgpu::VertexState {
            module: &shader,
            entry_point: Some("vs_main"),
            buffers: &[],
            compilation_options: Default::default(),
        },
        fragment: Some(wgpu::FragmentState {
            module: &shader,
            entry_point: Some("fs_main"),
            targets: &[Some(format.into())],
            compilation_options: Default::default(),
        }),
        primitive: wgpu::PrimitiveState::default(),
        depth_stencil: None,
        multisample: wgpu::MultisampleState::default(),
        multiview_mask: None,
        cache: None,
    })
}

fn fragment_entry(binding: u32, ty: wgpu::BindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty,
        count: None,
    }
}

/// Creates the pipelines once. `None` when there is no wgpu (the CPU image is used
/// then); otherwise how the GPU draws: whether the shader encodes sRGB itself (a linear
/// target format) and the fraction of the pixels it ray-marches (less on a CPU adapter).
pub fn init(cc: &eframe::CreationContext<'_>) -> Option<GpuInfo> {
    let rs = cc.wgpu_render_state.as_ref()?;
    let device = &rs.device;
    // the uniforms, then the density, the obstacles' distance, the fire and the sky
    // light: 3D float textures the shader reads texel by texel
    let mut entries = vec![fragment_entry(
        0,
        wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
    )];
    entries.extend((1..=4).map(|binding| {
        fragment_entry(
            binding,
            wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Float { filterable: false },
                view_dimension: wgpu::TextureViewDimension::D3,
                multisampled: false,
            },
        )
    }));
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("gasfx viewport"),
        entries: &entries,
    });
    let blit_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("gasfx blit"),
        entries: &[
            fragment_entry(
                0,
                wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: true },
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
            ),
            fragment_entry(
                1,
                wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
            ),
        ],
    });
    let format = rs.target_format;
    let march = pipeline(
        device,
        "gasfx viewport",
        include_str!("../../assets/viewport.wgsl"),
        &layout,
        format,
    );
    let blit = pipeline(
        device,
        "gasfx blit",
        include_str!("../../assets/blit.wgsl"),
        &blit_layout,
        format,
    );
    let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("gasfx viewport uniforms"),
        size: std::mem::size_of::<Uniforms>() as u64,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
        label: Some("gasfx blit"),
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        ..Default::default()
    });
    rs.renderer.write().callback_resources.insert(Gpu {
        pipeline: march,
        layout,
        uniforms,
        volume: None,
        solid: None,
        sky: None,
        bind: None,
        format,
        blit,
        blit_layout,
        sampler,
        image: None,
        blit_bind: None,
        shown: None,
    });
    let cpu_adapter = rs.adapter.get_info().device_type == wgpu::DeviceType::Cpu;
    Some(GpuInfo {
        encode_srgb: !format.is_srgb(),
        resolution: if cpu_adapter { 0.5 } else { 1.0 },
        adapter: rs.adapter.get_info().name,
    })
}

/// How the viewport draws with wgpu.
#[derive(Debug, Clone)]
pub struct GpuInfo {
    pub encode_srgb: bool,
    /// Ray-marched pixels per screen pixel along each axis.
    pub resolution: f32,
    pub adapter: String,
}

struct Paint {
    uniforms: Uniforms,
    frame: Arc<FrameView>,
    /// Identifies the frame's data (frame number and reset generation).
    key: u64,
    /// Size of the ray-marched image.
    size: [u32; 2],
    /// The look the sky's light through the smoke depends on.
    look: RenderParams,
}

/// What a sky-light volume was made for: the frame key, the density scale's bits and
/// the octaves (the ambient's strength scales it, and is not part of it).
type SkyKey = (u64, u32, u32, bool);

impl Paint {
    /// What the image shows: frame, camera and look (re-march only when it changes).
    fn shows(&self) -> Vec<u32> {
        let mut v: Vec<u32> = bytemuck::cast_slice(bytemuck::bytes_of(&self.uniforms)).to_vec();
        v.push(self.key as u32);
        v.push((self.key >> 32) as u32);
        v
    }

    /// Uploads the frame: the density straight from the frame's array (R32Float), the
    /// obstacles' distance samples (R32Float) only when they change (once per pose:
    /// frames of still obstacles share them).
    fn upload(&self, gpu: &mut Gpu, device: &wgpu::Device, queue: &wgpu::Queue) {
        let f = &self.frame;
        let size = [f.dims.nx as u32, f.dims.ny as u32, f.dims.nz as u32];
        let has_fire = f.fields.has(Channel::Flame);
        let texture = |label, format, size: [u32; 3]| {
            let tex = device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: extent(size),
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D3,
                format,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            });
            let view = tex.create_view(&wgpu::TextureViewDescriptor::default());
            (tex, view)
        };
        let write = |tex: &wgpu::Texture, bytes: &[u8], size: [u32; 3], texel: u32| {
            queue.write_texture(
                wgpu::TexelCopyTextureInfo {
                    texture: tex,
                    mip_level: 0,
                    origin: wgpu::Origin3d::ZERO,
                    aspect: wgpu::TextureAspect::All,
                },
                bytes,
                wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(size[0] * texel),
                    rows_per_image: Some(size[1]),
                },
                extent(size),
            );
        };
        let mut rebind = false;
        if gpu
            .volume
            .as_ref()
            .is_none_or(|v| v.size != size || v.has_fire != has_fire)
        {
            let (density, dv) = texture("gasfx density", wgpu::TextureFormat::R32Float, size);
            let (fire, fv) = texture(
                "gasfx fire",
                wgpu::TextureFormat::Rgba32Float,
                if has_fire { size } else { [1; 3] },
            );
            gpu.volume = Some(VolumeTextures {
                density,
                fire,
                has_fire,
                views: [dv, fv],
                size,
                key: None,
            });
            rebind = true;
        }
        let v = gpu.volume.as_mut().expect("made above");
        if v.key != Some(self.key) {
            write(&v.density, bytemuck::cast_slice(&extinction(f)), size, 4);
            if has_fire {
                write(&v.fire, bytemuck::cast_slice(&fire_texels(f)), size, 16);
            }
            v.key = Some(self.key);
        }
        let look = &self.look;
        let sky_key = (
            self.key,
            look.density_scale.to_bits(),
            look.octaves,
            look.ambient > 0.0,
        );
        if gpu.sky.as_ref().is_none_or(|t| t.key != sky_key) {
            let ext = extinction(f);
            let sky = render::SkyLight::new(&f.volume(&ext), look);
            let dims = sky.as_ref().map_or([1; 3], |s| {
                [s.dims.nx as u32, s.dims.ny as u32, s.dims.nz as u32]
            });
            let one = [1.0f32];
            let texels = sky.as_ref().map_or(&one[..], |s| &s.light[..]);
            if gpu.sky.as_ref().is_none_or(|t| t.dims != dims) {
                let (tex, view) = texture("gasfx sky", wgpu::TextureFormat::R32Float, dims);
                gpu.sky = Some(SkyTexture {
                    tex,
                    view,
                    dims,
                    key: sky_key,
                    min: [0.0; 4],
                    present: false,
                });
                rebind = true;
            }
            let t = gpu.sky.as_mut().expect("made above");
            write(&t.tex, bytemuck::cast_slice(texels), dims, 4);
            t.key = sky_key;
            (t.min, t.present) = match &sky {
                Some(s) => (v4(s.origin, s.cell), true),
                None => ([0.0; 4], false),
            };
        }
        let solid_id = f.surface.as_ref().map_or(0, |s| Arc::as_ptr(s) as usize);
        if gpu.solid.as_ref().is_none_or(|t| t.id != solid_id) {
            let (dims, far): ([u32; 3], [f32; 1]) = match &f.surface {
                Some(s) => (s.dims.map(|n| n as u32), [0.0]),
                None => ([1; 3], [f32::MAX]),
            };
            let (tex, view) = texture("gasfx solids", wgpu::TextureFormat::R32Float, dims);
            let samples = f.surface.as_ref().map_or(&far[..], |s| &s.sdf[..]);
            write(&tex, bytemuck::cast_slice(samples), dims, 4);
            gpu.solid = Some(SolidTexture { view, id: solid_id });
            rebind = true;
        }
        if rebind || gpu.bind.is_none() {
            let (v, sv) = (
                gpu.volume.as_ref().expect("made above"),
                gpu.solid.as_ref().expect("made above"),
            );
            let sky = &gpu.sky.as_ref().expect("made above").view;
            let views = [&v.views[0], &sv.view, &v.views[1], sky];
            let mut entries = vec![wgpu::BindGroupEntry {
                binding: 0,
                resource: gpu.uniforms.as_entire_binding(),
            }];
            entries.extend(
                views
                    .iter()
                    .zip(1..)
                    .map(|(view, binding)| wgpu::BindGroupEntry {
                        binding,
                        resource: wgpu::BindingResource::TextureView(view),
                    }),
            );
            gpu.bind = Some(device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("gasfx viewport"),
                layout: &gpu.layout,
                entries: &entries,
            }));
        }
    }

    fn image_target(&self, gpu: &mut Gpu, device: &wgpu::Device) -> wgpu::TextureView {
        if gpu.image.as_ref().is_none_or(|(_, s)| *s != self.size) {
            let tex = device.create_texture(&wgpu::TextureDescriptor {
                label: Some("gasfx viewport image"),
                size: wgpu::Extent3d {
                    width: self.size[0],
                    height: self.size[1],
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: gpu.format,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                    | wgpu::TextureUsages::TEXTURE_BINDING,
                view_formats: &[],
            });
            let view = tex.create_view(&wgpu::TextureViewDescriptor::default());
            gpu.blit_bind = Some(device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("gasfx blit"),
                layout: &gpu.blit_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::TextureView(&view),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::Sampler(&gpu.sampler),
                    },
                ],
            }));
            gpu.image = Some((tex, self.size));
            gpu.shown = None;
        }
        let (tex, _) = gpu.image.as_ref().expect("just made");
        tex.create_view(&wgpu::TextureViewDescriptor::default())
    }
}

impl CallbackTrait for Paint {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen: &egui_wgpu::ScreenDescriptor,
        _encoder: &mut wgpu::CommandEncoder,
        res: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        let Some(gpu) = res.get_mut::<Gpu>() else {
            return Vec::new();
        };
        self.upload(gpu, device, queue);
        let target = self.image_target(gpu, device);
        let shows = self.shows();
        if gpu.shown.as_ref() == Some(&shows) {
            return Vec::new();
        }
        let mut uniforms = self.uniforms;
        if let Some(t) = &gpu.sky {
            uniforms.sky_min = t.min;
            uniforms.extra[1] = f32::from(u8::from(t.present));
        }
        if let Some(fp) = &self.frame.flame {
            uniforms.flame_point = v4(fp.at, fp.min_d2);
            uniforms.flame_rad = v4(fp.rad, uniforms.flame_rad[3]);
        } else {
            uniforms.flame_rad[3] = 0.0;
        }
        queue.write_buffer(&gpu.uniforms, 0, bytemuck::bytes_of(&uniforms));
        let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("gasfx viewport"),
        });
        {
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("gasfx viewport"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &target,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            if let Some(bind) = &gpu.bind {
                pass.set_pipeline(&gpu.pipeline);
                pass.set_bind_group(0, bind, &[]);
                pass.draw(0..3, 0..1);
            }
        }
        gpu.shown = Some(shows);
        vec![enc.finish()]
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        res: &egui_wgpu::CallbackResources,
    ) {
        let Some(gpu) = res.get::<Gpu>() else { return };
        let Some(bind) = &gpu.blit_bind else { return };
        pass.set_pipeline(&gpu.blit);
        pass.set_bind_group(0, bind, &[]);
        pass.draw(0..3, 0..1);
    }
}

/// Frame key and camera bits of a CPU preview image.
type PreviewKey = (u64, [u32; 8]);

/// The CPU fallback: renders the shown frame on a thread when it or the camera changes.
#[derive(Default)]
pub struct CpuPreview {
    texture: Option<egui::TextureHandle>,
    /// What the texture shows (frame key, camera, size).
    shown: Option<PreviewKey>,
    pending: Option<(Receiver<egui::ColorImage>, PreviewKey)>,
}

fn camera_bits(c: &Camera, w: u32, h: u32) -> [u32; 8] {
    [
        c.target.x.to_bits(),
        c.target.y.to_bits(),
        c.target.z.to_bits(),
        c.yaw.to_bits(),
        c.pitch.to_bits(),
        c.distance.to_bits(),
        w,
        h,
    ]
}

/// The viewport's state.
pub struct Viewport {
    pub camera: Camera,
    pub overlays: Overlays,
    /// How wgpu draws (None: the CPU renderer's image is shown).
    pub gpu: Option<GpuInfo>,
    cpu: CpuPreview,
    /// The frame box the camera was fitted to (refit when it changes).
    fitted: Option<(Vec3, Vec3)>,
}

impl Viewport {
    pub fn new(gpu: Option<GpuInfo>) -> Self {
        Self {
            camera: Camera::fit(Vec3::ZERO, Vec3::ONE),
            overlays: Overlays::default(),
            gpu,
            cpu: CpuPreview::default(),
            fitted: None,
        }
    }

    pub fn fit(&mut self, frame: &FrameView) {
        let b = frame.domain;
        self.camera = Camera::fit(b.0, b.1);
        self.fitted = Some(b);
    }

    /// Draws the frame (or a hint when nothing is simulated yet). `key` changes whenever
    /// the frame's data does.
    pub fn show(
        &mut self,
        ui: &mut egui::Ui,
        frame: Option<&Arc<FrameView>>,
        key: u64,
        look: &RenderParams,
    ) {
        let (rect, resp) = ui.allocate_exact_size(ui.available_size(), Sense::click_and_drag());
        self.camera.handle(&resp, ui);
        let painter = ui.painter_at(rect);
        let Some(frame) = frame else {
            painter.rect_filled(rect, 0.0, Color32::from_gray(30));
            painter.text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "Press Play (Space) or Step (.) to simulate",
                egui::FontId::proportional(16.0),
                Color32::from_gray(180),
            );
            return;
        };
        if self.fitted != Some(frame.domain) {
            self.fit(frame);
        }
        let aspect = rect.width() / rect.height().max(1.0);
        let vp = self.camera.view_proj(aspect);
        if let Some(info) = &self.gpu {
            let ppp = ui.ctx().pixels_per_point() * info.resolution;
            let size = [
                ((rect.width() * ppp) as u32).max(1),
                ((rect.height() * ppp) as u32).max(1),
            ];
            let (bmin, bmax) = frame.bounds();
            let ld = look.light_direction.normalize_or_zero();
            let light = crate::render::LightTerms::of(look);
            let (fill, point) = (
                crate::render::fill_light(look),
                crate::render::point_light(look),
            );
            let u = Uniforms {
                inv_view_proj: vp.inverse().to_cols_array_2d(),
                camera: v4(self.camera.eye(), f32::from(info.encode_srgb)),
                box_min: v4(bmin, look.octaves.clamp(1, 8) as f32),
                box_max: v4(bmax, 0.0),
                dims: [
                    frame.dims.nx as f32,
                    frame.dims.ny as f32,
                    frame.dims.nz as f32,
                    1.0,
                ],
                shading: [
                    look.density_scale,
                    f32::from(self.overlays.solids),
                    light.phase_k,
                    light.lambert_k,
                ],
                light_dir: v4(ld, look.exposure),
                smoke_color: v4(look.smoke_color, look.albedo),
                soot_color: v4(
                    look.soot_color,
                    if frame.fields.has(Channel::Soot) {
                        1.0
                    } else {
                        0.0
                    },
                ),
                light_color: v4(light.light_rad, 0.0),
                ambient: v4(light.amb_rad, 0.0),
                sky_top: v4(look.background_top, 0.0),
                sky_bottom: v4(look.background_bottom, 0.0),
                rect: [0.0, 0.0, size[0] as f32, size[1] as f32],
                fire: [
                    if !frame.fields.has(Channel::Flame) {
                        0.0
                    } else {
                        look.flame_scale()
                    },
                    (BB_ENTRIES - 1) as f32,
                    BB_STEP_K,
                    crate::render::AMBIENT_K,
                ],
                solid_min: frame
                    .surface
                    .as_ref()
                    .map_or([0.0; 4], |s| v4(s.origin, s.spacing)),
                solid_max: frame
                    .surface
                    .as_ref()
                    .map_or([0.0; 4], |s| v4(s.max(), f32::from(self.overlays.solids))),
                // (set in `prepare`, once the sky-light volume and the flame's light are
                // made)
                sky_min: [0.0; 4],
                extra: [crate::render::SOLID_ALBEDO, 0.0, 0.0, 0.0],
                fill_dir: fill.map_or([0.0; 4], |(l, _)| v4(l, 1.0)),
                fill_rad: fill.map_or([0.0; 4], |(_, rad)| v4(rad, 0.0)),
                point_at: point.map_or([0.0; 4], |(at, _)| {
                    let dx = (bmax.x - bmin.x) / frame.dims.nx.max(1) as f32;
                    v4(at, dx * dx)
                }),
                point_rad: point.map_or([0.0; 4], |(_, rad)| v4(rad, 1.0)),
                flame_point: [0.0; 4],
                flame_rad: [
                    0.0,
                    0.0,
                    0.0,
                    if frame.fields.has(Channel::Flame) {
                        look.flame_scale() * look.flame_light.max(0.0) * light.phase_k
                    } else {
                        0.0
                    },
                ],
                blackbody: {
                    let t = crate::render::FlameTable::new(BB_ENTRIES, BB_STEP_K);
                    std::array::from_fn(|i| {
                        let c = t.chroma[i];
                        [c.x, c.y, c.z, t.ln_luminance[i]]
                    })
                },
            };
            painter.add(egui_wgpu::Callback::new_paint_callback(
                rect,
                Paint {
                    uniforms: u,
                    frame: frame.clone(),
                    key,
                    size,
                    look: look.clone(),
                },
            ));
        } else {
            self.cpu_image(ui, &painter, rect, frame, key, look);
        }
        self.overlay(&painter, rect, frame, vp);
    }

    fn cpu_image(
        &mut self,
        ui: &egui::Ui,
        painter: &egui::Painter,
        rect: Rect,
        frame: &Arc<FrameView>,
        key: u64,
        look: &RenderParams,
    ) {
        // a quarter of the pixels keeps the CPU preview interactive
        let w = ((rect.width() * 0.5) as u32).clamp(16, 960);
        let h = ((rect.height() * 0.5) as u32).clamp(16, 540);
        let want = (key, camera_bits(&self.camera, w, h));
        if let Some((rx, what)) = &self.cpu.pending
            && let Ok(img) = rx.try_recv()
        {
            self.cpu.shown = Some(*what);
            self.cpu.texture = Some(ui.ctx().load_texture(
                "gasfx-cpu-view",
                img,
                Default::default(),
            ));
            self.cpu.pending = None;
        }
        if self.cpu.shown != Some(want) && self.cpu.pending.is_none() {
            let (tx, rx) = channel();
            let f = frame.clone();
            let mut p = look.clone();
            p.width = w;
            p.height = h;
            p.camera_position = self.camera.eye();
            p.camera_target = self.camera.target;
            p.fov_deg = self.camera.fov_deg;
            p.ground = false;
            let ctx = ui.ctx().clone();
            std::thread::spawn(move || {
                let img = render::render(&f.volume(&f.density), &p);
                let _ = tx.send(egui::ColorImage::from_rgb(
                    [img.width() as usize, img.height() as usize],
                    img.as_raw(),
                ));
                ctx.request_repaint();
            });
            self.cpu.pending = Some((rx, want));
        }
        match &self.cpu.texture {
            Some(t) => {
                painter.image(
                    t.id(),
                    rect,
                    Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)),
                    Color32::WHITE,
                );
            }
            None => {
                painter.rect_filled(rect, 0.0, Color32::from_gray(30));
            }
        }
    }

    fn overlay(&self, painter: &egui::Painter, rect: Rect, frame: &FrameView, vp: Mat4) {
        let project = |p: Vec3| -> Option<Pos2> {
            let c = vp * Vec4::new(p.x, p.y, p.z, 1.0);
            if c.w <= 1e-6 {
                return None;
            }
            let n = c.truncate() / c.w;
            Some(Pos2::new(
                rect.min.x + (n.x * 0.5 + 0.5) * rect.width(),
                rect.min.y + (0.5 - n.y * 0.5) * rect.height(),
            ))
        };
        if self.overlays.domain {
            let outline = |(a, b): (Vec3, Vec3), stroke: Stroke| {
                let corner = |i: usize| {
                    Vec3::new(
                        if i & 1 == 0 { a.x } else { b.x },
                        if i & 2 == 0 { a.y } else { b.y },
                        if i & 4 == 0 { a.z } else { b.z },
                    )
                };
                for i in 0..8 {
                    for bit in [1, 2, 4] {
                        let j = i | bit;
                        if j != i
                            && let (Some(p), Some(q)) = (project(corner(i)), project(corner(j)))
                        {
                            painter.line_segment([p, q], stroke);
                        }
                    }
                }
            };
            outline(
                frame.domain,
                Stroke::new(1.0, Color32::from_rgba_unmultiplied(220, 220, 220, 110)),
            );
            // a sparse simulation's window, inside the box
            if frame.bounds() != frame.domain {
                outline(
                    frame.bounds(),
                    Stroke::new(1.0, Color32::from_rgba_unmultiplied(240, 170, 60, 120)),
                );
            }
        }
        if self.overlays.particles && !frame.particles.is_empty() {
            let vmax = frame
                .particles
                .iter()
                .map(|p| p[3])
                .fold(1e-6_f32, f32::max);
            for p in &frame.particles {
                if let Some(s) = project(Vec3::new(p[0], p[1], p[2])) {
                    painter.circle_filled(s, 1.6, speed_color(p[3] / vmax));
                }
            }
        }
    }
}

/// What the viewport's march attenuates by: smoke + soot, as the CPU renderer's.
fn extinction(f: &FrameView) -> std::borrow::Cow<'_, [f32]> {
    match f.fields.get(Channel::Soot) {
        Some(soot) => f.density.iter().zip(soot).map(|(d, s)| d + s).collect(),
        None => std::borrow::Cow::Borrowed(&f.density[..]),
    }
}

/// The fire texture's texels: (temperature above ambient, flame, soot, 0) per cell (the
/// frame has them where the graph burns; soot 0 where it has none).
fn fire_texels(f: &FrameView) -> Vec<[f32; 4]> {
    let (t, fl) = (&f.fields[Channel::Temperature], &f.fields[Channel::Flame]);
    let soot = f.fields.get(Channel::Soot);
    (0..t.len())
        .map(|c| [t[c], fl[c], soot.map_or(0.0, |s| s[c]), 0.0])
        .collect()
}

fn extent(size: [u32; 3]) -> wgpu::Extent3d {
    wgpu::Extent3d {
        width: size[0],
        height: size[1],
        depth_or_array_layers: size[2],
    }
}

fn v4(v: Vec3, w: f32) -> [f32; 4] {
    [v.x, v.y, v.z, w]
}

/// Blue (slow) through green to red (fast).
pub fn speed_color(t: f32) -> Color32 {
    let t = t.clamp(0.0, 1.0);
    let (r, g, b) = if t < 0.5 {
        let k = t * 2.0;
        (0.0, k, 1.0 - k)
    } else {
        let k = (t - 0.5) * 2.0;
        (k, 1.0 - k, 0.0)
    };
    Color32::from_rgb((r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8)
}
