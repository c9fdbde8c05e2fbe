//! The headless GPU context every kernel and the renderer share: adapter selection,
//! logging of the adapter and backend, device creation, and helpers for tests.
//!
//! Selection order: real GPUs (discrete, integrated, virtual) before software adapters
//! (lavapipe, llvmpipe), Vulkan/Metal/DX12 before GL. `NEEDLEPLAN_GPU_BACKEND`
//! (`vulkan`, `gl`, `metal`, `dx12`) restricts the backends, and `NEEDLEPLAN_ADAPTER`
//! picks an adapter whose name contains the given text.

use std::sync::{Arc, Mutex};

use crate::error::{Error, Result};

/// The compute backend the user asked for (D8).
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// GPU for bulk compute only when the adapter is a real GPU; else CPU.
    Auto,
    /// Always the GPU (a software adapter too); an error when there is none.
    Gpu,
    /// Always the CPU.
    Cpu,
}

/// A device and queue with what is known about the adapter behind them.
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    /// Uncaptured device errors (validation, out of memory, lost) since creation.
    errors: Arc<Mutex<Vec<String>>>,
}

impl std::fmt::Debug for GpuContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuContext")
            .field("adapter", &self.info.name)
            .field("backend", &self.info.backend)
            .finish()
    }
}

fn rank(info: &wgpu::AdapterInfo) -> (u8, u8) {
    let kind = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    };
    let backend = match info.backend {
        wgpu::Backend::Vulkan | wgpu::Backend::Metal | wgpu::Backend::Dx12 => 0,
        _ => 1,
    };
    (kind, backend)
}

/// The backends to try, in order: the one named by `NEEDLEPLAN_GPU_BACKEND`, else the
/// native APIs first and GL only when they offer no adapter (probing GL through EGL
/// prints warnings on machines without a display server).
fn backend_tiers() -> Vec<wgpu::Backends> {
    match std::env::var("NEEDLEPLAN_GPU_BACKEND").ok().as_deref() {
        Some("vulkan") => vec![wgpu::Backends::VULKAN],
        Some("gl") => vec![wgpu::Backends::GL],
        Some("metal") => vec![wgpu::Backends::METAL],
        Some("dx12") => vec![wgpu::Backends::DX12],
        _ => vec![wgpu::Backends::PRIMARY, wgpu::Backends::GL],
    }
}

/// On a headless machine without `XDG_RUNTIME_DIR`, the Vulkan and EGL window-system
/// probes print "XDG_RUNTIME_DIR is invalid" although no window is ever opened; give
/// them a private runtime folder (called once by [`GpuContext::new`];
/// the binary calls it first thing, before any thread starts).
pub fn headless_runtime_dir() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_some() {
        return;
    }
    #[cfg(unix)]
    let user = {
        use std::os::unix::fs::MetadataExt;
        std::fs::metadata("/proc/self")
            .map(|m| m.uid())
            .unwrap_or(0)
    };
    #[cfg(not(unix))]
    let user = 0;
    let dir = std::env::temp_dir().join(format!("needleplan-runtime-{user}"));
    if std::fs::create_dir_all(&dir).is_ok() {
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700));
        }
        std::env::set_var("XDG_RUNTIME_DIR", &dir);
    }
}

/// The adapter a context opens: among those of the first backend tier that offers any
/// ([`backend_tiers`]), the one `NEEDLEPLAN_ADAPTER` names (a case-insensitive part of
/// its name) if set, else the best by [`rank`] (discrete GPUs first, software last).
fn best_adapter(validation: bool) -> Result<wgpu::Adapter> {
    static RUNTIME_DIR: std::sync::Once = std::sync::Once::new();
    RUNTIME_DIR.call_once(headless_runtime_dir);
    let want = std::env::var("NEEDLEPLAN_ADAPTER")
        .ok()
        .map(|w| w.to_lowercase());
    for backends in backend_tiers() {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        desc.backends = backends;
        desc.flags = if validation {
            wgpu::InstanceFlags::VALIDATION | wgpu::InstanceFlags::DEBUG
        } else {
            wgpu::InstanceFlags::empty()
        };
        let instance = wgpu::Instance::new(desc);
        let mut adapters = pollster::block_on(instance.enumerate_adapters(backends));
        if let Some(want) = &want {
            adapters.retain(|a| a.get_info().name.to_lowercase().contains(want));
        }
        adapters.sort_by_key(|a| rank(&a.get_info()));
        if let Some(a) = adapters.into_iter().next() {
            return Ok(a);
        }
    }
    Err(Error::Gpu(
        "no GPU adapter found; install a Vulkan or GL driver (Debian: apt-get install \
         libvulkan1 mesa-vulkan-drivers libegl1 libegl-mesa0 libgl1-mesa-dri)"
            .into(),
    ))
}

/// True for software rasterisers (lavapipe, llvmpipe, SwiftShader, WARP).
fn is_software(info: &wgpu::AdapterInfo) -> bool {
    info.device_type == wgpu::DeviceType::Cpu
        || ["llvmpipe", "lavapipe", "swiftshader", "warp"]
            .iter()
            .any(|s| info.name.to_lowercase().contains(s))
}

/// One line naming an adapter, its kind, backend and driver.
fn describe_info(info: &wgpu::AdapterInfo) -> String {
    format!("{} ({:?}, {:?})", info.name, info.device_type, info.backend)
}

impl GpuContext {
    /// Creates a headless context on the best adapter ([`best_adapter`]). `validation`
    /// turns on API validation (tests).
    pub fn new(validation: bool) -> Result<Self> {
        Self::open(best_adapter(validation)?)
    }

    /// Opens a device on `adapter`.
    fn open(adapter: wgpu::Adapter) -> Result<Self> {
        let info = adapter.get_info();
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("needleplan"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| Error::Gpu(format!("cannot open device on {}: {e}", info.name)))?;
        let errors = Arc::new(Mutex::new(Vec::new()));
        let sink = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            let msg = e.to_string();
            log::error!("GPU error: {msg}");
            if let Ok(mut v) = sink.lock() {
                v.push(msg);
            }
        }));
        log::info!(
            "GPU adapter: {} ({:?}, {:?} backend, driver {} {})",
            info.name,
            info.device_type,
            info.backend,
            info.driver,
            info.driver_info
        );
        Ok(GpuContext {
            device,
            queue,
            info,
            limits,
            errors,
        })
    }

    /// True for software rasterisers (lavapipe, llvmpipe, SwiftShader, WARP).
    pub fn is_software(&self) -> bool {
        is_software(&self.info)
    }

    /// One line describing the adapter, for logs and manifests.
    pub fn describe(&self) -> String {
        describe_info(&self.info)
    }

    /// Largest storage buffer binding in bytes.
    pub fn max_storage_binding(&self) -> u64 {
        self.limits
            .max_storage_buffer_binding_size
            .min(self.limits.max_buffer_size)
    }

    /// Takes the device errors seen since the last call; an error if there were any.
    pub fn check_errors(&self) -> Result<()> {
        let errs: Vec<String> = self
            .errors
            .lock()
            .map(|mut v| std::mem::take(&mut *v))
            .unwrap_or_default();
        if errs.is_empty() {
            Ok(())
        } else {
            Err(Error::Gpu(errs.join("; ")))
        }
    }

    /// Waits for all submitted work.
    pub fn wait(&self) -> Result<()> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| Error::Gpu(format!("device poll failed: {e}")))?;
        self.check_errors()
    }

    /// Copies `size` bytes of `src` back to the host (src needs COPY_SRC).
    pub fn read_buffer(&self, src: &wgpu::Buffer, size: u64) -> Result<Vec<u8>> {
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("readback"),
            });
        enc.copy_buffer_to_buffer(src, 0, &staging, 0, size);
        self.queue.submit([enc.finish()]);
        let slice = staging.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.wait()?;
        rx.recv()
            .map_err(|_| Error::Gpu("readback channel closed".into()))?
            .map_err(|e| Error::Gpu(format!("buffer map failed: {e}")))?;
        let data = slice
            .get_mapped_range()
            .map_err(|e| Error::Gpu(format!("mapped range: {e}")))?
            .to_vec();
        staging.unmap();
        Ok(data)
    }
}

/// Decides whether bulk compute runs on the GPU (D8). Returns the context to use, or
/// `None` for the CPU path; warns once when the GPU was wanted but is unavailable.
pub fn select_compute(backend: Backend) -> Result<Option<GpuContext>> {
    match backend {
        Backend::Cpu => Ok(None),
        Backend::Gpu => GpuContext::new(false).map(Some),
        // A software adapter is only named: no device is opened on it (that alone took
        // tens of ms on lavapipe).
        Backend::Auto => match best_adapter(false) {
            Ok(a) if !is_software(&a.get_info()) => GpuContext::open(a).map(Some),
            Ok(a) => {
                log::info!(
                    "software adapter {}: bulk compute runs on the CPU (faster here, D8)",
                    describe_info(&a.get_info())
                );
                Ok(None)
            }
            Err(e) => {
                eprintln!("warning: {e}; computing on the CPU");
                Ok(None)
            }
        },
    }
}

/// A context for GPU tests: `None` (with the reason printed) when no adapter exists,
/// unless `NEEDLEPLAN_REQUIRE_GPU=1`, which turns the skip into a failure.
pub fn test_context() -> Option<GpuContext> {
    match GpuContext::new(true) {
        Ok(ctx) => {
            eprintln!("GPU test on {}", ctx.describe());
            Some(ctx)
        }
        Err(e) => {
            if std::env::var("NEEDLEPLAN_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                panic!("NEEDLEPLAN_REQUIRE_GPU=1 but no GPU: {e}");
            }
            eprintln!("skipping GPU test: {e}");
            None
        }
    }
}
