//! Exact 3-D Euclidean distance transform on the GPU (D2): `shaders/edt_axis.wgsl`, one
//! dispatch per voxel axis, one invocation per line. CPU twin: [`super::cpu`].
//!
//! The whole volume is processed in one buffer when it fits one storage binding
//! ([`GpuContext::max_storage_binding`]). Larger volumes are processed in chunks of whole
//! lines: slabs of z-slices for the x and y passes, then slabs of y-rows for the z pass,
//! each uploaded, transformed and read back in turn. [`EdtPipeline::with_chunk_limit`]
//! forces small chunks (tests check chunked == unchunked).

use wgpu::util::DeviceExt;

use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::volume::Grid;

use super::cpu::{self, EMPTY};
use super::TieOrder;

/// Uniform parameters of one axis pass. Keep in sync with `Params` in
/// `shaders/edt_axis.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
struct EdtParams {
    nx: u32,
    ny: u32,
    nz: u32,
    axis: u32,
    w: f32,
    lines: u32,
    row_width: u32,
    /// 1: carry the feature transform.
    ft: u32,
    /// The whole grid's dimensions (features are its linear voxel indices).
    gnx: u32,
    gny: u32,
    gnz: u32,
    /// The order among equidistant features ([`TieOrder::packed`]).
    order: u32,
}
const _: () = assert!(std::mem::size_of::<EdtParams>() == 48);

const WORKGROUP: u32 = 64; // keep in sync with @workgroup_size in edt_axis.wgsl

/// The EDT compute pipeline, built once per device.
#[derive(Debug)]
pub struct EdtPipeline {
    layout: wgpu::BindGroupLayout,
    pipeline: wgpu::ComputePipeline,
    chunk_limit: Option<u64>,
}

/// What a box's pass needs of the whole grid: its dimensions (features are its linear
/// indices) and the packed order among equidistant features.
#[derive(Clone, Copy)]
struct Whole {
    dims: [u32; 3],
    order: u32,
}

/// Storage buffers for one box (chunk) of voxels.
struct BoxBuffers {
    data: wgpu::Buffer,
    sv: wgpu::Buffer,
    sf: wgpu::Buffer,
    sz: wgpu::Buffer,
    /// Features and the roots' features (4 bytes when features are not carried).
    feat: wgpu::Buffer,
    sfe: wgpu::Buffer,
}

fn storage_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only: false },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

impl EdtPipeline {
    /// Compiles the shader and builds the pipeline on `ctx`'s device.
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        let device = &ctx.device;
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("edt_axis.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/edt_axis.wgsl").into()),
        });
        let mut entries = vec![wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: wgpu::BufferSize::new(std::mem::size_of::<EdtParams>() as u64),
            },
            count: None,
        }];
        entries.extend((1..=6).map(storage_entry));
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("edt_axis"),
            entries: &entries,
        });
        let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("edt_axis"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("edt_axis"),
            layout: Some(&pl),
            module: &module,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
        ctx.wait()?;
        Ok(EdtPipeline {
            layout,
            pipeline,
            chunk_limit: None,
        })
    }

    /// Limits every chunk's buffers to `bytes` (at most the device's binding limit), so
    /// that small volumes are processed in chunks too. For tests and memory caps.
    pub fn with_chunk_limit(mut self, bytes: u64) -> Self {
        self.chunk_limit = Some(bytes);
        self
    }

    fn limit_bytes(&self, ctx: &GpuContext) -> u64 {
        let dev = ctx.max_storage_binding();
        self.chunk_limit.map_or(dev, |c| c.min(dev)) / 4 * 4
    }

    /// Squared distance (mm² for the given `spacing`; voxel units for unit spacing) from
    /// every voxel centre to the nearest voxel centre where `mask` is true, as
    /// [`cpu::edt_squared`]: [`cpu::FAR_SQ`] when there is no feature.
    pub fn run_squared(
        &self,
        ctx: &GpuContext,
        mask: &[bool],
        dims: [usize; 3],
        spacing: [f64; 3],
    ) -> Result<Vec<f32>> {
        let mut d = self.run_raw(ctx, mask, dims, spacing)?;
        for x in &mut d {
            if *x >= EMPTY {
                *x = cpu::FAR_SQ;
            }
        }
        Ok(d)
    }

    /// Distance (mm) to the nearest voxel centre where `mask` is true, as [`cpu::edt`].
    pub fn run(&self, ctx: &GpuContext, mask: &[bool], grid: &Grid) -> Result<Vec<f32>> {
        let sp = grid.spacing();
        let mut d = self.run_raw(ctx, mask, grid.dims, [sp.x, sp.y, sp.z])?;
        cpu::sqrt_in_place(&mut d);
        Ok(d)
    }

    /// Distance (mm) and feature transform, as [`cpu::edt_ft`].
    pub fn run_ft(
        &self,
        ctx: &GpuContext,
        mask: &[bool],
        grid: &Grid,
    ) -> Result<(Vec<f32>, Vec<u32>)> {
        if mask.len() >= cpu::NO_FEATURE as usize {
            return Err(Error::Gpu(format!(
                "EDT: grid {:?} has too many voxels for u32 features",
                grid.dims
            )));
        }
        let sp = grid.spacing();
        let mut feat: Vec<u32> = (0..mask.len())
            .map(|i| if mask[i] { i as u32 } else { cpu::NO_FEATURE })
            .collect();
        let order = TieOrder::of(grid);
        let mut d = self.run_inner(
            ctx,
            mask,
            grid.dims,
            [sp.x, sp.y, sp.z],
            Some((&mut feat, order)),
        )?;
        cpu::sqrt_in_place(&mut d);
        Ok((d, feat))
    }

    /// Squared EDT with `EMPTY` for "no feature".
    pub(crate) fn run_raw(
        &self,
        ctx: &GpuContext,
        mask: &[bool],
        dims: [usize; 3],
        spacing: [f64; 3],
    ) -> Result<Vec<f32>> {
        self.run_inner(ctx, mask, dims, spacing, None)
    }

    /// The passes; `feat` (initialised to each site's own index) is carried along when
    /// given, ties going to the first feature in its order.
    fn run_inner(
        &self,
        ctx: &GpuContext,
        mask: &[bool],
        dims: [usize; 3],
        spacing: [f64; 3],
        feat: Option<(&mut Vec<u32>, TieOrder)>,
    ) -> Result<Vec<f32>> {
        let (mut feat, order) = match feat {
            Some((f, o)) => (Some(f), o.packed()),
            None => (None, 0),
        };
        let g = Whole {
            dims: dims.map(|d| d as u32),
            order,
        };
        cpu::check(mask.len(), dims, spacing)?;
        let w = cpu::weights(spacing);
        let [nx, ny, nz] = dims;
        let limit = self.limit_bytes(ctx);
        let voxels_fit = (limit / 4) as usize;
        let too_big = |what: &str| {
            Error::Gpu(format!(
                "EDT: one {what} of the {dims:?} grid exceeds the chunk limit of {limit} bytes"
            ))
        };
        if nx * ny > voxels_fit {
            return Err(too_big("z-slice"));
        }
        if nx * nz > voxels_fit {
            return Err(too_big("y-row block"));
        }
        if mask.len() > u32::MAX as usize {
            return Err(Error::Gpu(format!(
                "EDT: grid {dims:?} has too many voxels for u32 indices"
            )));
        }
        let mut data: Vec<f32> = mask.iter().map(|&m| if m { 0.0 } else { EMPTY }).collect();
        let ft = feat.is_some();
        if mask.len() <= voxels_fit {
            let bufs = self.buffers(ctx, mask.len(), ft);
            let f = feat.as_deref_mut().map(|f| &mut f[..]);
            return self.run_box(ctx, &bufs, [nx, ny, nz], &[0, 1, 2], w, &data, f, g);
        }
        // x and y passes on slabs of whole z-slices.
        let kz = voxels_fit / (nx * ny);
        let bufs = self.buffers(ctx, nx * ny * kz.min(nz), ft);
        for k0 in (0..nz).step_by(kz) {
            let k1 = (k0 + kz).min(nz);
            let range = nx * ny * k0..nx * ny * k1;
            let f = feat.as_deref_mut().map(|f| &mut f[range.clone()]);
            let out = self.run_box(
                ctx,
                &bufs,
                [nx, ny, k1 - k0],
                &[0, 1],
                w,
                &data[range.clone()],
                f,
                g,
            )?;
            data[range].copy_from_slice(&out);
        }
        drop(bufs);
        if nz == 1 {
            return Ok(data);
        }
        // z pass on slabs of whole y-rows: box (nx, j1 - j0, nz), gathered row by row.
        let jy = voxels_fit / (nx * nz);
        let bufs = self.buffers(ctx, nx * nz * jy.min(ny), ft);
        let mut block = Vec::with_capacity(nx * nz * jy.min(ny));
        let mut fblock: Vec<u32> = Vec::new();
        for j0 in (0..ny).step_by(jy) {
            let j1 = (j0 + jy).min(ny);
            block.clear();
            fblock.clear();
            for k in 0..nz {
                let start = nx * (j0 + ny * k);
                block.extend_from_slice(&data[start..start + nx * (j1 - j0)]);
                if let Some(f) = feat.as_deref() {
                    fblock.extend_from_slice(&f[start..start + nx * (j1 - j0)]);
                }
            }
            let fb = ft.then_some(&mut fblock[..]);
            let out = self.run_box(ctx, &bufs, [nx, j1 - j0, nz], &[2], w, &block, fb, g)?;
            for k in 0..nz {
                let start = nx * (j0 + ny * k);
                let len = nx * (j1 - j0);
                data[start..start + len].copy_from_slice(&out[len * k..len * (k + 1)]);
                if let Some(f) = feat.as_deref_mut() {
                    f[start..start + len].copy_from_slice(&fblock[len * k..len * (k + 1)]);
                }
            }
        }
        Ok(data)
    }

    fn buffers(&self, ctx: &GpuContext, voxels: usize, ft: bool) -> BoxBuffers {
        let size = (voxels.max(1) * 4) as u64;
        let make_sized = |label: &str, extra: wgpu::BufferUsages, size: u64| {
            ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::STORAGE | extra,
                mapped_at_creation: false,
            })
        };
        let make = |label: &str, extra: wgpu::BufferUsages| make_sized(label, extra, size);
        let fsize = if ft { size } else { 4 };
        BoxBuffers {
            data: make(
                "edt data",
                wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
            ),
            sv: make("edt roots", wgpu::BufferUsages::empty()),
            sf: make("edt heights", wgpu::BufferUsages::empty()),
            sz: make("edt starts", wgpu::BufferUsages::empty()),
            feat: make_sized(
                "edt features",
                wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
                fsize,
            ),
            sfe: make_sized("edt root features", wgpu::BufferUsages::empty(), fsize),
        }
    }

    /// Uploads `host` (a box of `dims` voxels), runs the passes along `axes`, reads back;
    /// `feat` (the box's features) is carried along and overwritten when given.
    #[allow(clippy::too_many_arguments)]
    fn run_box(
        &self,
        ctx: &GpuContext,
        bufs: &BoxBuffers,
        dims: [usize; 3],
        axes: &[usize],
        w: [f32; 3],
        host: &[f32],
        feat: Option<&mut [u32]>,
        whole: Whole,
    ) -> Result<Vec<f32>> {
        ctx.queue
            .write_buffer(&bufs.data, 0, bytemuck::cast_slice(host));
        if let Some(f) = feat.as_deref() {
            ctx.queue
                .write_buffer(&bufs.feat, 0, bytemuck::cast_slice(f));
        }
        let mut enc = ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("edt") });
        let max_wg = ctx.limits.max_compute_workgroups_per_dimension.max(1);
        for &axis in axes {
            let lines = (dims[0] * dims[1] * dims[2] / dims[axis]) as u32;
            let groups = lines.div_ceil(WORKGROUP);
            let gx = groups.clamp(1, max_wg);
            let gy = groups.div_ceil(gx).max(1);
            let params = EdtParams {
                nx: dims[0] as u32,
                ny: dims[1] as u32,
                nz: dims[2] as u32,
                axis: axis as u32,
                w: w[axis],
                lines,
                row_width: gx * WORKGROUP,
                ft: u32::from(feat.is_some()),
                gnx: whole.dims[0],
                gny: whole.dims[1],
                gnz: whole.dims[2],
                order: whole.order,
            };
            let ubuf = ctx
                .device
                .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("edt params"),
                    contents: bytemuck::bytes_of(&params),
                    usage: wgpu::BufferUsages::UNIFORM,
                });
            let bind = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("edt_axis"),
                layout: &self.layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: ubuf.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: bufs.data.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: bufs.sv.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 3,
                        resource: bufs.sf.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 4,
                        resource: bufs.sz.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 5,
                        resource: bufs.feat.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 6,
                        resource: bufs.sfe.as_entire_binding(),
                    },
                ],
            });
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("edt_axis"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups(gx, gy, 1);
        }
        ctx.queue.submit([enc.finish()]);
        let bytes = ctx.read_buffer(&bufs.data, (host.len() * 4) as u64)?;
        if let Some(f) = feat {
            let fb = ctx.read_buffer(&bufs.feat, (f.len() * 4) as u64)?;
            f.copy_from_slice(&bytemuck::pod_collect_to_vec::<u8, u32>(&fb));
        }
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }
}
