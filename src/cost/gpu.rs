//! GPU edge evaluator (D9): the WGSL twin of [`super::cpu::CpuEvaluator`] in
//! `shaders/edge_cost.wgsl`, one invocation per edge, f32 arithmetic.
//!
//! The host does the f64 parts that decide *which* elements an edge has (the global
//! arc-length cells, D5) so both evaluators visit the same elements; the kernel does the
//! per-element sampling. Agreement with the CPU twin is tested to 1e-5 relative on f_D.
//!
//! Exact clearance (`cost.clearance = "exact"`, D2): the GPU runs the trilinear bound as
//! a pre-filter with a safety margin [`GPU_MARGIN_MM`] above r_c and, where it proves
//! every element clear, f_D and `min_dist` from the feature-transform candidates. An
//! edge with any element it does not prove clear comes back as uncertain and the host
//! evaluates it with the CPU twin ([`CpuEvaluator`]: exact minimum near the margin).
//! The margin exceeds the f32 error of the bound (well under 1e-3 mm for coordinates
//! and distances of brain volumes), so every edge the GPU clears the CPU pre-filter
//! clears too, and every other edge *is* decided by the CPU: the decisions are the
//! CPU's, flip for flip (tested on random and recorded batches).

use std::sync::Mutex;

use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

use super::cpu::{cell_weight, cells, element_spacing, CpuEvaluator};
use super::{EdgeEval, EdgeEvaluator, EdgeQuery, MAX_CLASSES};
use crate::error::{Error, Result};
use crate::field::{DistanceFields, FAR};
use crate::gpu::GpuContext;
use crate::scenario::CostParams;

/// Largest g(d), as in the CPU twin.
const G_MAX: f32 = 1.0e3;

/// In exact mode the GPU's bound must clear r_c by this much (mm) for the GPU to decide
/// an element; otherwise the CPU decides the edge.
pub const GPU_MARGIN_MM: f32 = 1.0e-3;

// Keep in sync with shaders/edge_cost.wgsl (struct Edge).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct GpuEdge {
    start: [f32; 4],
    head: [f32; 4],
    normal: [f32; 4],
    weights: [f32; 4],
    count: [u32; 4],
}
const _: () = assert!(std::mem::size_of::<GpuEdge>() == 80);

// Keep in sync with shaders/edge_cost.wgsl (struct Params).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct GpuParams {
    voxel_from_world: [[f32; 4]; 4],
    world_from_voxel: [[f32; 4]; 4],
    spacing2: [f32; 4],
    dims: [u32; 4],
    h: f32,
    a1: f32,
    a2: f32,
    eps: f32,
    r_c: f32,
    g_max: f32,
    n_edges: u32,
    far: f32,
    exact: u32,
    margin: f32,
    n_vox: u32,
    /// Bit a: voxel axis a runs against its world axis (`TieOrder::flipped`).
    flips: u32,
}
const _: () = assert!(std::mem::size_of::<GpuParams>() == 208);

// Keep in sync with shaders/edge_cost.wgsl (struct Eval).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct GpuEval {
    min_dist: [f32; 4],
    cost: f32,
    f_d: f32,
    collides: u32,
    elements: u32,
}
const _: () = assert!(std::mem::size_of::<GpuEval>() == 32);

/// Buffers that grow with the largest batch seen.
struct Buffers {
    capacity: usize,
    edges: wgpu::Buffer,
    evals: wgpu::Buffer,
    readback: wgpu::Buffer,
    bind: wgpu::BindGroup,
}

/// Evaluates edge batches on the GPU.
pub struct GpuEvaluator<'a> {
    ctx: &'a GpuContext,
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    params: GpuParams,
    uniform: wgpu::Buffer,
    fields: Vec<wgpu::Buffer>,
    features: wgpu::Buffer,
    h: f64,
    state: Mutex<Option<Buffers>>,
    /// The CPU twin: finishes the edges the GPU leaves uncertain (exact mode).
    cpu: Option<CpuEvaluator<'a>>,
}

impl std::fmt::Debug for GpuEvaluator<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuEvaluator").field("h", &self.h).finish()
    }
}

fn mat(m: glam::DMat4) -> [[f32; 4]; 4] {
    m.as_mat4().to_cols_array_2d()
}

impl<'a> GpuEvaluator<'a> {
    /// Uploads the fields and builds the pipeline. Errors when a field does not fit one
    /// storage binding of the device (the caller then evaluates on the CPU).
    pub fn new(ctx: &'a GpuContext, fields: &'a DistanceFields, cost: &CostParams) -> Result<Self> {
        let n_o = fields.classes();
        if n_o == 0 || n_o > MAX_CLASSES {
            return Err(Error::Input(format!(
                "edge evaluation supports 1 to {MAX_CLASSES} obstacle classes, got {n_o}"
            )));
        }
        let bytes = (fields.grid.len() * 4) as u64;
        if bytes > ctx.max_storage_binding() {
            return Err(Error::Gpu(format!(
                "a distance field of {bytes} bytes exceeds the device's storage binding limit of {} bytes",
                ctx.max_storage_binding()
            )));
        }
        let exact = cost.clearance == crate::scenario::Clearance::Exact;
        let cpu = if exact {
            Some(CpuEvaluator::new(fields, cost)?)
        } else {
            None
        };
        let fbytes = if exact {
            (fields.grid.len() * 4 * n_o) as u64
        } else {
            4
        };
        if fbytes > ctx.max_storage_binding() || fields.grid.len() * n_o >= u32::MAX as usize {
            return Err(Error::Gpu(format!(
                "the feature transforms ({fbytes} bytes) exceed the device's storage binding limit of {} bytes",
                ctx.max_storage_binding()
            )));
        }
        let dev = &ctx.device;
        let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("edge_cost.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/edge_cost.wgsl").into()),
        });
        let storage = |binding: u32, read_only: bool| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let mut entries = vec![
            wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            },
            storage(1, true),
            storage(2, false),
        ];
        for b in 3..8 {
            entries.push(storage(b, true));
        }
        let layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("edge_cost"),
            entries: &entries,
        });
        let pl = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("edge_cost"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("edge_cost"),
            layout: Some(&pl),
            module: &module,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
        let fbufs: Vec<wgpu::Buffer> = fields
            .fields
            .iter()
            .enumerate()
            .map(|(c, f)| {
                dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some(&format!("field {c}")),
                    contents: bytemuck::cast_slice(f),
                    usage: wgpu::BufferUsages::STORAGE,
                })
            })
            .collect();
        let features = if exact {
            let mut all: Vec<u32> = Vec::with_capacity(fields.grid.len() * n_o);
            for f in &fields.features {
                all.extend_from_slice(f);
            }
            dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("features"),
                contents: bytemuck::cast_slice(&all),
                usage: wgpu::BufferUsages::STORAGE,
            })
        } else {
            dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("features (unused)"),
                contents: bytemuck::cast_slice(&[0u32]),
                usage: wgpu::BufferUsages::STORAGE,
            })
        };
        let sp = fields.grid.spacing();
        let h = element_spacing(fields, cost);
        let d = fields.grid.dims;
        let params = GpuParams {
            voxel_from_world: mat(fields.grid.voxel_from_world()),
            world_from_voxel: mat(fields.grid.world_from_voxel),
            spacing2: [
                (sp.x * sp.x) as f32,
                (sp.y * sp.y) as f32,
                (sp.z * sp.z) as f32,
                0.0,
            ],
            dims: [d[0] as u32, d[1] as u32, d[2] as u32, n_o as u32],
            h: h as f32,
            a1: cost.a1 as f32,
            a2: cost.a2 as f32,
            eps: cost.epsilon_d as f32,
            r_c: cost.r_c as f32,
            g_max: G_MAX,
            n_edges: 0,
            far: FAR,
            exact: u32::from(exact),
            margin: GPU_MARGIN_MM,
            n_vox: fields.grid.len() as u32,
            flips: {
                let o = crate::field::TieOrder::of(&fields.grid);
                (0..3).map(|a| u32::from(o.flipped(a)) << a).sum()
            },
        };
        let uniform = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("edge_cost params"),
            size: std::mem::size_of::<GpuParams>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        ctx.check_errors()?;
        Ok(GpuEvaluator {
            ctx,
            pipeline,
            layout,
            params,
            uniform,
            fields: fbufs,
            features,
            h,
            state: Mutex::new(None),
            cpu,
        })
    }

    fn buffers(&self, n: usize) -> Buffers {
        let dev = &self.ctx.device;
        let capacity = n.next_power_of_two().max(256);
        let edges = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("edges"),
            size: (capacity * std::mem::size_of::<GpuEdge>()) as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let eval_size = (capacity * std::mem::size_of::<GpuEval>()) as u64;
        let evals = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("evals"),
            size: eval_size,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let readback = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("evals readback"),
            size: eval_size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let f = |c: usize| self.fields[c.min(self.fields.len() - 1)].as_entire_binding();
        let bind = dev.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("edge_cost"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: self.uniform.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: edges.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: evals.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: f(0),
                },
                wgpu::BindGroupEntry {
                    binding: 4,
                    resource: f(1),
                },
                wgpu::BindGroupEntry {
                    binding: 5,
                    resource: f(2),
                },
                wgpu::BindGroupEntry {
                    binding: 6,
                    resource: f(3),
                },
                wgpu::BindGroupEntry {
                    binding: 7,
                    resource: self.features.as_entire_binding(),
                },
            ],
        });
        Buffers {
            capacity,
            edges,
            evals,
            readback,
            bind,
        }
    }

    /// Packs one query; the element cells and end weights are computed in f64 exactly
    /// as the CPU twin does.
    fn pack(&self, q: &EdgeQuery) -> GpuEdge {
        let h = self.h;
        let (k0, k1) = cells(q.s0, q.arc.length, h);
        let n = (k1 - k0).max(0) as u32;
        let w_of = |k: i64| cell_weight(q, h, k);
        let s_first = (k0 as f64 + 0.5) * h - q.s0;
        let a = &q.arc;
        GpuEdge {
            start: [
                a.start.x as f32,
                a.start.y as f32,
                a.start.z as f32,
                a.kappa as f32,
            ],
            head: [
                a.head.x as f32,
                a.head.y as f32,
                a.head.z as f32,
                s_first as f32,
            ],
            normal: [
                a.normal.x as f32,
                a.normal.y as f32,
                a.normal.z as f32,
                a.length as f32,
            ],
            weights: [
                if n > 0 { w_of(k0) as f32 } else { 0.0 },
                if n > 0 { w_of(k1 - 1) as f32 } else { 0.0 },
                q.l_min as f32,
                0.0,
            ],
            count: [n, 0, 0, 0],
        }
    }
}

impl EdgeEvaluator for GpuEvaluator<'_> {
    fn evaluate(&self, edges: &[EdgeQuery], out: &mut Vec<EdgeEval>) -> Result<()> {
        out.clear();
        if edges.is_empty() {
            return Ok(());
        }
        let packed: Vec<GpuEdge> = edges.iter().map(|q| self.pack(q)).collect();
        let mut guard = self
            .state
            .lock()
            .map_err(|_| Error::Gpu("edge evaluator state poisoned".into()))?;
        if guard.as_ref().is_none_or(|b| b.capacity < edges.len()) {
            *guard = Some(self.buffers(edges.len()));
        }
        let b = guard.as_ref().expect("buffers allocated");
        let mut params = self.params;
        params.n_edges = edges.len() as u32;
        let q = &self.ctx.queue;
        q.write_buffer(&self.uniform, 0, bytemuck::bytes_of(&params));
        q.write_buffer(&b.edges, 0, bytemuck::cast_slice(&packed));
        let mut enc = self
            .ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("edge_cost"),
            });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("edge_cost"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &b.bind, &[]);
            pass.dispatch_workgroups((edges.len() as u32).div_ceil(64), 1, 1);
        }
        let size = (edges.len() * std::mem::size_of::<GpuEval>()) as u64;
        enc.copy_buffer_to_buffer(&b.evals, 0, &b.readback, 0, size);
        q.submit([enc.finish()]);
        let slice = b.readback.slice(..size);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.ctx.wait()?;
        rx.recv()
            .map_err(|_| Error::Gpu("readback channel closed".into()))?
            .map_err(|e| Error::Gpu(format!("buffer map failed: {e}")))?;
        {
            let data = slice
                .get_mapped_range()
                .map_err(|e| Error::Gpu(format!("mapped range: {e}")))?;
            let evals: &[GpuEval] = bytemuck::cast_slice(&data);
            out.extend(evals.iter().map(|g| EdgeEval {
                cost: g.cost as f64,
                f_d: g.f_d as f64,
                min_dist: g.min_dist,
                collides: g.collides != 0,
                elements: g.elements,
            }));
            if let Some(cpu) = &self.cpu {
                // Uncertain edges (collides = 2): the CPU twin decides.
                let todo: Vec<usize> = (0..evals.len())
                    .filter(|&i| evals[i].collides == 2)
                    .collect();
                let done: Vec<EdgeEval> = if todo.len() >= 64 {
                    use rayon::prelude::*;
                    todo.par_iter()
                        .map(|&i| cpu.evaluate_one(&edges[i]))
                        .collect()
                } else {
                    todo.iter().map(|&i| cpu.evaluate_one(&edges[i])).collect()
                };
                for (&i, e) in todo.iter().zip(done) {
                    out[i] = e;
                }
            }
        }
        b.readback.unmap();
        Ok(())
    }
}
