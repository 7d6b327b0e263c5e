//! Instance, adapter and device: choosing the adapter (`FBS_WGPU_ADAPTER`), requesting the
//! device with the adapter's own limits, and catching wgpu's errors instead of panicking.

use std::sync::{Arc, Mutex};

use crate::WgpuError;

/// Environment variable that picks the adapter by a case-insensitive substring of its name.
pub const ADAPTER_ENV: &str = "FBS_WGPU_ADAPTER";

/// Errors wgpu reported outside an error scope, and device loss; shared with wgpu's callbacks.
#[derive(Default)]
pub(crate) struct ErrorSink {
    pub(crate) uncaptured: Mutex<Vec<String>>,
    pub(crate) lost: Mutex<Option<String>>,
}

impl ErrorSink {
    pub(crate) fn take_uncaptured(&self) -> Vec<String> {
        self.uncaptured
            .lock()
            .map(|mut v| std::mem::take(&mut *v))
            .unwrap_or_default()
    }

    pub(crate) fn lost(&self) -> Option<String> {
        self.lost.lock().ok().and_then(|l| l.clone())
    }
}

/// The device and what we know about it.
pub(crate) struct Gpu {
    pub(crate) device: wgpu::Device,
    pub(crate) queue: wgpu::Queue,
    pub(crate) info: wgpu::AdapterInfo,
    pub(crate) limits: wgpu::Limits,
    pub(crate) timestamps: bool,
    pub(crate) errors: Arc<ErrorSink>,
}

fn instance() -> wgpu::Instance {
    // Backends and flags may be overridden by wgpu's usual variables (WGPU_BACKEND, ...).
    wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle().with_env())
}

fn rank(t: wgpu::DeviceType) -> u32 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

/// The adapter to use: the first whose name contains `$FBS_WGPU_ADAPTER` (ignoring case), or
/// else the most capable kind (discrete, integrated, virtual, other, then CPU).
pub(crate) fn select_adapter() -> Result<wgpu::Adapter, WgpuError> {
    let inst = instance();
    let mut adapters = pollster::block_on(inst.enumerate_adapters(wgpu::Backends::all()));
    if adapters.is_empty() {
        return Err(WgpuError::NoAdapter(
            "wgpu found no adapter (no Vulkan, Metal or DX12 driver; for a software Vulkan \
             driver install Mesa's lavapipe, e.g. `apt-get install mesa-vulkan-drivers`)"
                .into(),
        ));
    }
    let wanted = std::env::var(ADAPTER_ENV)
        .ok()
        .filter(|s| !s.trim().is_empty());
    if let Some(w) = wanted {
        let key = w.trim().to_lowercase();
        let names: Vec<String> = adapters
            .iter()
            .map(|a| {
                let i = a.get_info();
                format!("{} ({:?})", i.name, i.backend)
            })
            .collect();
        return match adapters
            .iter()
            .position(|a| a.get_info().name.to_lowercase().contains(&key))
        {
            Some(i) => Ok(adapters.swap_remove(i)),
            None => Err(WgpuError::AdapterNotFound {
                wanted: w,
                available: names.join(", "),
            }),
        };
    }
    adapters.sort_by_key(|a| rank(a.get_info().device_type));
    Ok(adapters.swap_remove(0))
}

/// One line about an adapter: name, backend, driver.
pub(crate) fn describe_info(i: &wgpu::AdapterInfo) -> String {
    let driver = match (i.driver.is_empty(), i.driver_info.is_empty()) {
        (true, true) => String::from("unknown driver"),
        (false, true) => i.driver.clone(),
        (true, false) => i.driver_info.clone(),
        (false, false) => format!("{} {}", i.driver, i.driver_info),
    };
    format!(
        "{} ({:?}, {:?}, {})",
        i.name, i.backend, i.device_type, driver
    )
}

impl Gpu {
    /// Select the adapter and open the device, with timestamp queries where offered.
    pub(crate) fn open() -> Result<Gpu, WgpuError> {
        let adapter = select_adapter()?;
        let info = adapter.get_info();
        let limits = adapter.limits();
        let timestamps = adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let mut required_features = wgpu::Features::empty();
        if timestamps {
            required_features |= wgpu::Features::TIMESTAMP_QUERY;
        }
        let desc = wgpu::DeviceDescriptor {
            label: Some("fbs"),
            required_features,
            required_limits: limits.clone(),
            ..Default::default()
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&desc))
            .map_err(|e| WgpuError::RequestDevice(format!("{}: {e}", info.name)))?;
        Ok(Gpu::on_device(device, queue, info))
    }

    /// Use a device opened elsewhere, with the limits and features it was opened with
    /// (timestamp queries where it has them). Installs the error sink on it: wgpu errors
    /// outside an error scope, from any user of the device, fail the next frame instead of
    /// panicking.
    pub(crate) fn on_device(
        device: wgpu::Device,
        queue: wgpu::Queue,
        info: wgpu::AdapterInfo,
    ) -> Gpu {
        let limits = device.limits();
        let timestamps = device.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let errors = Arc::new(ErrorSink::default());
        {
            let sink = Arc::clone(&errors);
            device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
                if let Ok(mut v) = sink.uncaptured.lock() {
                    v.push(e.to_string());
                }
            }));
        }
        {
            let sink = Arc::clone(&errors);
            device.set_device_lost_callback(move |reason, msg| {
                if let Ok(mut l) = sink.lost.lock() {
                    *l = Some(format!("{reason:?}: {msg}"));
                }
            });
        }
        Gpu {
            device,
            queue,
            info,
            limits,
            timestamps,
            errors,
        }
    }
}

/// The adapter that [`crate::WgpuCaster::new`] would use, described.
pub(crate) fn describe() -> Result<String, WgpuError> {
    let a = select_adapter()?;
    Ok(describe_info(&a.get_info()))
}
