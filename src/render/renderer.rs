//! The offscreen renderer: meshes with per-vertex colours into an RGBA image, with a
//! depth buffer, 4× MSAA, headlight + ambient shading and transparent surfaces.
//! Cameras frame a bounding box from preset views (lateral, superior, frontal) or an
//! orbit, orthographic or perspective.

use glam::{Mat4, Vec3, Vec4Swizzles};
use image::RgbaImage;
use wgpu::util::DeviceExt;

use super::mesh::Mesh;
use crate::error::{Error, Result};
use crate::gpu::GpuContext;

const SAMPLES: u32 = 4;
const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// Uniforms of `shaders/mesh.wgsl`. Keep in sync with `Globals` in mesh.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
struct Globals {
    view_proj: [[f32; 4]; 4],
    light_dir: [f32; 4],
    params: [f32; 4],
}
const _: () = assert!(std::mem::size_of::<Globals>() == 96);

/// One vertex as the pipeline reads it. Keep in sync with `VsIn` in mesh.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
struct Vertex {
    position: [f32; 3],
    normal: [f32; 3],
    color: [f32; 4],
}
const _: () = assert!(std::mem::size_of::<Vertex>() == 40);

/// Lighting constants shared by the shader (through `Globals::params`) and the CPU twin.
pub const AMBIENT: f32 = 0.35;
pub const DIFFUSE: f32 = 0.65;
pub const SPECULAR: f32 = 0.12;
pub const SHININESS: f32 = 24.0;

/// CPU twin of `fs_main` in mesh.wgsl: the shaded sRGB colour (alpha unchanged) of a
/// surface with `color` and `normal` lit by a headlight along `light_dir` (unit).
pub fn shade_cpu(color: [f32; 4], normal: Vec3, light_dir: Vec3) -> [f32; 4] {
    let d = if normal.length() > 1e-6 {
        normal.normalize().dot(light_dir).abs()
    } else {
        1.0
    };
    let diffuse = AMBIENT + DIFFUSE * d;
    let spec = SPECULAR * d.powf(SHININESS);
    let c = |x: f32| (x * diffuse + spec).min(1.0);
    [c(color[0]), c(color[1]), c(color[2]), color[3]]
}

/// One mesh in a [`Scene`].
#[derive(Clone, Debug)]
pub struct SceneItem {
    pub mesh: Mesh,
    /// 1 = opaque; below 1 the mesh is blended (no depth writes, drawn after opaque).
    pub opacity: f32,
    /// Draw back faces too. Off for closed meshes wound counter-clockwise seen from
    /// outside (all generated meshes here), whose back faces are culled when opaque.
    pub two_sided: bool,
}

/// What to draw: meshes with opacities, and a background colour.
#[derive(Clone, Debug)]
pub struct Scene {
    pub items: Vec<SceneItem>,
    /// sRGB background, [0, 1].
    pub background: [f32; 3],
}

impl Default for Scene {
    fn default() -> Self {
        Scene {
            items: Vec::new(),
            background: [1.0, 1.0, 1.0],
        }
    }
}

impl Scene {
    /// Adds a closed, outward-wound `mesh` drawn with `opacity` in (0, 1] (values
    /// below 1 are transparent).
    pub fn add(&mut self, mesh: Mesh, opacity: f32) {
        self.items.push(SceneItem {
            mesh,
            opacity: opacity.clamp(0.0, 1.0),
            two_sided: false,
        });
    }

    /// Adds an open or arbitrarily wound `mesh`; both sides are drawn.
    pub fn add_two_sided(&mut self, mesh: Mesh, opacity: f32) {
        self.items.push(SceneItem {
            mesh,
            opacity: opacity.clamp(0.0, 1.0),
            two_sided: true,
        });
    }

    /// Bounds of all meshes, or `None` when there are none.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        self.items
            .iter()
            .filter_map(|it| it.mesh.bounds())
            .reduce(|(a, b), (c, d)| (a.min(c), b.max(d)))
    }
}

/// Orthographic or perspective projection.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// Parallel projection; the box fits the view.
    Orthographic,
    /// Perspective with this vertical field of view in degrees.
    Perspective { fov_y_deg: f32 },
}

/// Preset viewing directions in RAS+ world space (x right, y anterior, z superior).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum View {
    /// From the left (camera at −x), superior up, anterior to the image's left.
    LateralLeft,
    /// From the right (camera at +x).
    LateralRight,
    /// From above (camera at +z), anterior up, the subject's right to the image's right.
    Superior,
    /// From the front (camera at +y), superior up.
    Frontal,
    /// Orbit: azimuth in degrees about +z from the +y (front) direction towards +x,
    /// elevation in degrees above the horizontal plane.
    Orbit {
        azimuth_deg: f32,
        elevation_deg: f32,
    },
}

impl View {
    /// Unit vector from the target towards the camera, and the up vector.
    fn eye_dir_up(self) -> (Vec3, Vec3) {
        match self {
            View::LateralLeft => (-Vec3::X, Vec3::Z),
            View::LateralRight => (Vec3::X, Vec3::Z),
            View::Superior => (Vec3::Z, Vec3::Y),
            View::Frontal => (Vec3::Y, Vec3::Z),
            View::Orbit {
                azimuth_deg,
                elevation_deg,
            } => {
                let (az, el) = (azimuth_deg.to_radians(), elevation_deg.to_radians());
                let dir = Vec3::new(az.sin() * el.cos(), az.cos() * el.cos(), el.sin());
                let up = if el.cos().abs() < 1e-3 {
                    Vec3::Y
                } else {
                    Vec3::Z
                };
                (dir, up)
            }
        }
    }
}

/// A camera: view and projection matrices for an image of a given aspect ratio.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub view_from_world: Mat4,
    pub clip_from_view: Mat4,
    /// Unit vector from the scene towards the camera (the headlight direction).
    pub toward_eye: Vec3,
}

impl Camera {
    /// Frames the box `lo..hi` (mm) from `view` for an image `width`/`height`, with a
    /// margin of `margin` (fraction of the box, e.g. 0.05).
    pub fn framing(
        view: View,
        projection: Projection,
        lo: Vec3,
        hi: Vec3,
        aspect: f32,
        margin: f32,
    ) -> Camera {
        let center = (lo + hi) * 0.5;
        let radius = ((hi - lo).length() * 0.5).max(1e-3);
        let (dir, up) = view.eye_dir_up();
        let aspect = if aspect.is_finite() && aspect > 0.0 {
            aspect
        } else {
            1.0
        };
        let corners: Vec<Vec3> = (0..8)
            .map(|c| {
                Vec3::new(
                    if c & 1 == 0 { lo.x } else { hi.x },
                    if c & 2 == 0 { lo.y } else { hi.y },
                    if c & 4 == 0 { lo.z } else { hi.z },
                )
            })
            .collect();
        match projection {
            Projection::Orthographic => {
                let eye = center + dir * radius * 3.0;
                let view_m = Mat4::look_at_rh(eye, center, up);
                let (mut ex, mut ey) = (1e-3f32, 1e-3f32);
                for c in &corners {
                    let v = (view_m * c.extend(1.0)).xyz() - (view_m * center.extend(1.0)).xyz();
                    ex = ex.max(v.x.abs());
                    ey = ey.max(v.y.abs());
                }
                let half_h = ey.max(ex / aspect) * (1.0 + margin);
                let half_w = half_h * aspect;
                let proj = Mat4::orthographic_rh(
                    -half_w,
                    half_w,
                    -half_h,
                    half_h,
                    radius * 1.5,
                    radius * 4.5,
                );
                Camera {
                    view_from_world: view_m,
                    clip_from_view: proj,
                    toward_eye: dir,
                }
            }
            Projection::Perspective { fov_y_deg } => {
                let fov = fov_y_deg.clamp(5.0, 120.0).to_radians();
                let fov_x = 2.0 * ((fov / 2.0).tan() * aspect).atan();
                let half = (fov / 2.0).min(fov_x / 2.0);
                let dist = radius * (1.0 + margin) / half.sin();
                let eye = center + dir * dist;
                Camera {
                    view_from_world: Mat4::look_at_rh(eye, center, up),
                    clip_from_view: Mat4::perspective_rh(
                        fov,
                        aspect,
                        (dist - radius * 1.2).max(dist * 0.01),
                        dist + radius * 1.2,
                    ),
                    toward_eye: dir,
                }
            }
        }
    }

    /// Clip from world.
    pub fn clip_from_world(&self) -> Mat4 {
        self.clip_from_view * self.view_from_world
    }

    /// Pixel position (x right, y down, pixel centres at +0.5) and depth in [0, 1] of
    /// world point `p` in an image of `width` × `height`; `None` behind the camera.
    pub fn project(&self, p: Vec3, width: u32, height: u32) -> Option<Vec3> {
        let c = self.clip_from_world() * p.extend(1.0);
        if c.w <= 0.0 {
            return None;
        }
        let n = c.xyz() / c.w;
        Some(Vec3::new(
            (n.x * 0.5 + 0.5) * width as f32,
            (0.5 - n.y * 0.5) * height as f32,
            n.z,
        ))
    }
}

/// Pipelines for drawing meshes offscreen. Build once per [`GpuContext`].
pub struct Renderer {
    /// Opaque with back faces culled, opaque two-sided, transparent (two-sided).
    opaque: wgpu::RenderPipeline,
    opaque_two_sided: wgpu::RenderPipeline,
    transparent: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
}

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer").finish_non_exhaustive()
    }
}

/// WGSL source of the mesh shader.
pub const MESH_WGSL: &str = include_str!("../../shaders/mesh.wgsl");

impl Renderer {
    /// Builds the opaque and transparent mesh pipelines.
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        let device = &ctx.device;
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("mesh.wgsl"),
            source: wgpu::ShaderSource::Wgsl(MESH_WGSL.into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("mesh globals"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("mesh"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x4];
        let make = |transparent: bool, cull: bool| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(if transparent {
                    "mesh transparent"
                } else {
                    "mesh opaque"
                }),
                layout: Some(&pl),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &[Some(wgpu::VertexBufferLayout {
                        array_stride: std::mem::size_of::<Vertex>() as u64,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &attrs,
                    })],
                },
                primitive: wgpu::PrimitiveState {
                    topology: wgpu::PrimitiveTopology::TriangleList,
                    cull_mode: cull.then_some(wgpu::Face::Back),
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(!transparent),
                    depth_compare: Some(wgpu::CompareFunction::Less),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState {
                    count: SAMPLES,
                    mask: !0,
                    alpha_to_coverage_enabled: false,
                },
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some("fs_main"),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: COLOR_FORMAT,
                        blend: transparent.then_some(wgpu::BlendState::ALPHA_BLENDING),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let renderer = Renderer {
            opaque: make(false, true),
            opaque_two_sided: make(false, false),
            transparent: make(true, false),
            layout,
        };
        ctx.check_errors()?;
        // One tiny frame with every pipeline, so that shader compilation (slow on
        // software rasterisers) happens here rather than in the first figure.
        let mut warm = Scene::default();
        let tri = Mesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::Y], vec![0, 1, 2]);
        warm.add(tri.clone(), 1.0);
        warm.add_two_sided(tri.clone(), 1.0);
        warm.add(tri, 0.5);
        let cam = Camera::framing(
            View::Frontal,
            Projection::Orthographic,
            Vec3::ZERO,
            Vec3::ONE,
            1.0,
            0.0,
        );
        renderer.render(ctx, &warm, &cam, 8, 8)?;
        Ok(renderer)
    }

    /// Renders `scene` through `camera` into a `width` × `height` image. Opaque meshes
    /// are drawn first with depth writes; transparent ones after, farthest first, with
    /// depth test but no depth writes.
    pub fn render(
        &self,
        ctx: &GpuContext,
        scene: &Scene,
        camera: &Camera,
        width: u32,
        height: u32,
    ) -> Result<RgbaImage> {
        let max = ctx.limits.max_texture_dimension_2d;
        if width == 0 || height == 0 || width > max || height > max {
            return Err(Error::Param {
                name: "image size",
                msg: format!("{width}×{height} is outside 1..={max}"),
            });
        }
        for it in &scene.items {
            it.mesh.validate()?;
        }
        let device = &ctx.device;
        let globals = Globals {
            view_proj: camera.clip_from_world().to_cols_array_2d(),
            light_dir: camera
                .toward_eye
                .normalize_or(Vec3::Z)
                .extend(0.0)
                .to_array(),
            params: [AMBIENT, DIFFUSE, SPECULAR, SHININESS],
        };
        let ubuf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("mesh globals"),
            contents: bytemuck::bytes_of(&globals),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("mesh globals"),
            layout: &self.layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: ubuf.as_entire_binding(),
            }],
        });
        // Transparent meshes sorted far to near by their centre's view depth.
        let depth_of = |m: &Mesh| {
            m.bounds()
                .map(|(lo, hi)| (camera.view_from_world * ((lo + hi) * 0.5).extend(1.0)).z)
                .unwrap_or(0.0)
        };
        let items = &scene.items;
        let mut order: Vec<usize> = (0..items.len())
            .filter(|&i| items[i].opacity >= 1.0)
            .collect();
        let mut trans: Vec<usize> = (0..items.len())
            .filter(|&i| items[i].opacity < 1.0 && items[i].opacity > 0.0)
            .collect();
        trans.sort_by(|&a, &b| depth_of(&items[a].mesh).total_cmp(&depth_of(&items[b].mesh)));
        order.extend(trans);
        let mut buffers = Vec::new();
        for &i in &order {
            let it = &items[i];
            let m = &it.mesh;
            if m.indices.is_empty() {
                continue;
            }
            let verts: Vec<Vertex> = (0..m.positions.len())
                .map(|v| {
                    let c = m.colors[v];
                    Vertex {
                        position: m.positions[v].to_array(),
                        normal: m.normals[v].to_array(),
                        color: [c[0], c[1], c[2], c[3] * it.opacity],
                    }
                })
                .collect();
            let vb = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("mesh vertices"),
                contents: bytemuck::cast_slice(&verts),
                usage: wgpu::BufferUsages::VERTEX,
            });
            let ib = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("mesh indices"),
                contents: bytemuck::cast_slice(&m.indices),
                usage: wgpu::BufferUsages::INDEX,
            });
            let pipeline = if it.opacity < 1.0 {
                &self.transparent
            } else if it.two_sided {
                &self.opaque_two_sided
            } else {
                &self.opaque
            };
            buffers.push((vb, ib, m.indices.len() as u32, pipeline));
        }
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let tex = |label, format, samples, usage| {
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
        let msaa = tex(
            "msaa colour",
            COLOR_FORMAT,
            SAMPLES,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        );
        let resolve = tex(
            "resolved colour",
            COLOR_FORMAT,
            1,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        );
        let depth = tex(
            "depth",
            DEPTH_FORMAT,
            SAMPLES,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        );
        let (msaa_v, resolve_v, depth_v) = (
            msaa.create_view(&Default::default()),
            resolve.create_view(&Default::default()),
            depth.create_view(&Default::default()),
        );
        let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("render"),
        });
        {
            let bg = scene.background;
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("mesh pass"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &msaa_v,
                    depth_slice: None,
                    resolve_target: Some(&resolve_v),
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color {
                            r: bg[0] as f64,
                            g: bg[1] as f64,
                            b: bg[2] as f64,
                            a: 1.0,
                        }),
                        store: wgpu::StoreOp::Discard,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &depth_v,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &bind, &[]);
            for (vb, ib, count, pipeline) in &buffers {
                pass.set_pipeline(pipeline);
                pass.set_vertex_buffer(0, vb.slice(..));
                pass.set_index_buffer(ib.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..*count, 0, 0..1);
            }
        }
        let row = width * 4;
        let padded =
            row.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let out = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("render readback"),
            size: padded as u64 * height as u64,
            usage: wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &resolve,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &out,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded),
                    rows_per_image: Some(height),
                },
            },
            size,
        );
        ctx.queue.submit([enc.finish()]);
        let bytes = ctx.read_buffer(&out, padded as u64 * height as u64)?;
        let mut pixels = Vec::with_capacity((row * height) as usize);
        for y in 0..height as usize {
            let start = y * padded as usize;
            pixels.extend_from_slice(&bytes[start..start + row as usize]);
        }
        for a in pixels.iter_mut().skip(3).step_by(4) {
            *a = 255;
        }
        RgbaImage::from_raw(width, height, pixels)
            .ok_or_else(|| Error::Gpu("readback size mismatch".into()))
    }
}
