//! Loader, instance, validation, physical-device choice and the logical device.
//!
//! - The loader (`libvulkan.so.1`, `vulkan-1.dll`, ...) is opened at run time by ash's `loaded`
//!   feature: a machine without one gets [`VulkanError::NoLoader`], not a link failure.
//! - The instance asks for Vulkan 1.1 or later (up to 1.3, whatever the loader offers). With
//!   validation on, it enables `VK_LAYER_KHRONOS_validation` (with synchronisation validation
//!   where the layer offers `VK_EXT_validation_features`) and a `VK_EXT_debug_utils` messenger
//!   that records every warning and error in a [`Messages`] sink shared with the callback; the
//!   messenger is also chained into instance creation, so instance-level messages are kept too.
//! - Physical devices must offer Vulkan 1.1 and a compute queue. `FBS_VULKAN_DEVICE` picks by a
//!   case-insensitive substring of the name; else the most capable kind wins (discrete,
//!   integrated, virtual, other, CPU). [`choose`] is the pure part, tested without a device.
//! - The queue family: the first with compute and timestamps, else the first with compute.
//!   Timestamps are used when `timestampPeriod > 0` and the family has `timestampValidBits > 0`.
//! - The kernel is plain f32 SPIR-V (no `shaderFloat64`, no `shaderInt64`; naga is held to
//!   the `Shader` capability), so no feature is required. One is used where offered:
//!   `shaderZeroInitializeWorkgroupMemory` (Vulkan 1.3, or
//!   `VK_KHR_zero_initialize_workgroup_memory`), which lets the driver zero the workgroup
//!   memory WGSL requires zeroed, instead of naga's polyfill (stores and a barrier in every
//!   workgroup, a cost `fbs-bench scaling --backends vulkan` shows). wgpu does the same.
//!   And `robustBufferAccess2` (`VK_EXT_robustness2`, with `robustBufferAccess`), under which
//!   the driver makes an out-of-bounds buffer read give zero and drops an out-of-bounds
//!   write: the kernel then needs no bounds checks of its own on buffers (naga's
//!   `ReadZeroSkipWrite` checks otherwise, the same behaviour at a cost in every buffer
//!   access: about a fifth of a frame on lavapipe). wgpu does the same.
//!
//! Destruction is in reverse: [`Gpu`]'s `Drop` destroys the device (its owner has destroyed
//! every object made from it), then [`Instance`]'s `Drop` the messenger and the instance.

use std::ffi::{c_void, CStr};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use ash::vk;

use crate::memory::Table;
use crate::{vk_error, VulkanError};

/// Environment variable that picks the device by a case-insensitive substring of its name.
pub const DEVICE_ENV: &str = "FBS_VULKAN_DEVICE";
/// Environment variable that turns validation on (`1`, `true`, `yes`, `on`).
pub const VALIDATION_ENV: &str = "FBS_VULKAN_VALIDATION";
/// The Khronos validation layer.
pub const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

/// Validation messages recorded by the debug messenger.
#[derive(Default)]
pub(crate) struct Messages {
    list: Mutex<Vec<String>>,
    errors: AtomicUsize,
}

impl Messages {
    pub(crate) fn all(&self) -> Vec<String> {
        self.list.lock().map(|v| v.clone()).unwrap_or_default()
    }

    pub(crate) fn error_count(&self) -> usize {
        self.errors.load(Ordering::SeqCst)
    }

    /// The messages from index `from` on.
    pub(crate) fn since(&self, from: usize) -> Vec<String> {
        self.list
            .lock()
            .map(|v| v.get(from..).map(<[String]>::to_vec).unwrap_or_default())
            .unwrap_or_default()
    }

    pub(crate) fn len(&self) -> usize {
        self.list.lock().map(|v| v.len()).unwrap_or(0)
    }

    fn push(&self, error: bool, msg: String) {
        if error {
            self.errors.fetch_add(1, Ordering::SeqCst);
        }
        if let Ok(mut v) = self.list.lock() {
            v.push(msg);
        }
    }
}

/// The debug-utils callback: records the message; never panics, never aborts the call.
unsafe extern "system" fn on_message(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user: *mut c_void,
) -> vk::Bool32 {
    if user.is_null() || data.is_null() {
        return vk::FALSE;
    }
    // SAFETY: `user` is the `Arc<Messages>` pointer given at creation; the Arc is kept alive
    // by the `Instance` until after the messenger and the instance are destroyed. `data` is
    // valid for the duration of the callback.
    let (sink, data) = unsafe { (&*(user as *const Messages), &*data) };
    let text = |c: Option<&CStr>| {
        c.map(|c| c.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    // SAFETY: the strings are null-terminated or null, per the Vulkan specification.
    let (id, msg) = unsafe {
        (
            text(data.message_id_name_as_c_str()),
            text(data.message_as_c_str()),
        )
    };
    let error = severity.contains(vk::DebugUtilsMessageSeverityFlagsEXT::ERROR);
    let level = if error { "error" } else { "warning" };
    let kind = if types.contains(vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION) {
        "validation"
    } else if types.contains(vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE) {
        "performance"
    } else {
        "general"
    };
    let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        sink.push(error, format!("{level} ({kind}) {id}: {msg}"));
    }));
    vk::FALSE
}

fn messenger_info(sink: &Arc<Messages>) -> vk::DebugUtilsMessengerCreateInfoEXT<'static> {
    vk::DebugUtilsMessengerCreateInfoEXT::default()
        .message_severity(
            vk::DebugUtilsMessageSeverityFlagsEXT::WARNING
                | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR,
        )
        .message_type(
            vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
        )
        .pfn_user_callback(Some(on_message))
        .user_data(Arc::as_ptr(sink) as *mut c_void)
}

/// The loader and the instance, with the debug messenger when validating.
pub(crate) struct Instance {
    pub(crate) entry: ash::Entry,
    pub(crate) instance: ash::Instance,
    /// The `apiVersion` the instance was created with.
    pub(crate) api: u32,
    debug: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    /// Kept alive for the callback's `user_data` until after the instance is destroyed.
    pub(crate) messages: Arc<Messages>,
}

/// `major.minor.patch` of a packed Vulkan version.
pub(crate) fn version(v: u32) -> String {
    format!(
        "{}.{}.{}",
        vk::api_version_major(v),
        vk::api_version_minor(v),
        vk::api_version_patch(v)
    )
}

fn has_extension(list: &[vk::ExtensionProperties], name: &CStr) -> bool {
    list.iter().any(|e| e.extension_name_as_c_str() == Ok(name))
}

impl Instance {
    /// Load the loader and create the instance (with validation if `validate`).
    pub(crate) fn new(validate: bool) -> Result<Instance, VulkanError> {
        // SAFETY: loading the system's Vulkan loader runs its initialisers; that is the
        // documented way to use the `loaded` feature.
        let entry =
            unsafe { ash::Entry::load() }.map_err(|e| VulkanError::NoLoader(e.to_string()))?;
        // SAFETY: plain queries on a loaded entry.
        let loader = unsafe { entry.try_enumerate_instance_version() }
            .map_err(vk_error("vkEnumerateInstanceVersion"))?
            .unwrap_or(vk::API_VERSION_1_0);
        if loader < vk::API_VERSION_1_1 {
            return Err(VulkanError::LoaderTooOld {
                found: version(loader),
            });
        }
        let api = loader.min(vk::API_VERSION_1_3);
        let api =
            vk::make_api_version(0, vk::api_version_major(api), vk::api_version_minor(api), 0);
        let messages = Arc::new(Messages::default());

        let mut layers: Vec<*const std::ffi::c_char> = Vec::new();
        let mut extensions: Vec<*const std::ffi::c_char> = Vec::new();
        let mut sync_validation = false;
        if validate {
            // SAFETY: plain queries.
            let available = unsafe { entry.enumerate_instance_layer_properties() }
                .map_err(vk_error("vkEnumerateInstanceLayerProperties"))?;
            if !available
                .iter()
                .any(|l| l.layer_name_as_c_str() == Ok(VALIDATION_LAYER))
            {
                return Err(VulkanError::ValidationUnavailable(format!(
                    "the layer {} is not installed (Debian: apt-get install vulkan-validationlayers)",
                    VALIDATION_LAYER.to_string_lossy()
                )));
            }
            layers.push(VALIDATION_LAYER.as_ptr());
            // SAFETY: plain queries.
            let (global, from_layer) = unsafe {
                (
                    entry.enumerate_instance_extension_properties(None),
                    entry.enumerate_instance_extension_properties(Some(VALIDATION_LAYER)),
                )
            };
            let global = global.map_err(vk_error("vkEnumerateInstanceExtensionProperties"))?;
            let from_layer = from_layer.unwrap_or_default();
            let debug_name = ash::ext::debug_utils::NAME;
            if !has_extension(&global, debug_name) && !has_extension(&from_layer, debug_name) {
                return Err(VulkanError::ValidationUnavailable(
                    "neither the loader nor the validation layer offers VK_EXT_debug_utils".into(),
                ));
            }
            extensions.push(debug_name.as_ptr());
            let vf = ash::ext::validation_features::NAME;
            if has_extension(&from_layer, vf) || has_extension(&global, vf) {
                extensions.push(vf.as_ptr());
                sync_validation = true;
            }
        }

        let app = vk::ApplicationInfo::default()
            .application_name(c"fbs")
            .application_version(1)
            .engine_name(c"fbs-vulkan")
            .engine_version(1)
            .api_version(api);
        let enabled_features = [vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION];
        let mut features =
            vk::ValidationFeaturesEXT::default().enabled_validation_features(&enabled_features);
        let mut chained = messenger_info(&messages);
        let mut info = vk::InstanceCreateInfo::default()
            .application_info(&app)
            .enabled_layer_names(&layers)
            .enabled_extension_names(&extensions);
        if validate {
            info = info.push_next(&mut chained);
            if sync_validation {
                info = info.push_next(&mut features);
            }
        }
        // SAFETY: every pointer in `info` outlives the call.
        let instance = unsafe { entry.create_instance(&info, None) }.map_err(|e| match e {
            vk::Result::ERROR_INCOMPATIBLE_DRIVER => VulkanError::NoDevice(
                "the Vulkan loader found no driver (Debian: apt-get install mesa-vulkan-drivers \
                 for the lavapipe CPU driver)"
                    .into(),
            ),
            e => vk_error("vkCreateInstance")(e),
        })?;
        let mut me = Instance {
            entry,
            instance,
            api,
            debug: None,
            messages,
        };
        if validate {
            let du = ash::ext::debug_utils::Instance::new(&me.entry, &me.instance);
            // SAFETY: the instance is valid; the callback's user data outlives the messenger.
            let m = unsafe { du.create_debug_utils_messenger(&messenger_info(&me.messages), None) }
                .map_err(vk_error("vkCreateDebugUtilsMessengerEXT"))?;
            me.debug = Some((du, m));
        }
        Ok(me)
    }

    pub(crate) fn validating(&self) -> bool {
        self.debug.is_some()
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        // SAFETY: every device made from this instance has been destroyed (Gpu's Drop runs
        // first); the messenger goes before the instance.
        unsafe {
            if let Some((du, m)) = self.debug.take() {
                du.destroy_debug_utils_messenger(m, None);
            }
            self.instance.destroy_instance(None);
        }
    }
}

/// What the choice of a device looks at.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Candidate {
    pub(crate) name: String,
    pub(crate) kind: vk::PhysicalDeviceType,
    pub(crate) api: u32,
    /// Queue family with compute, and its `timestampValidBits`.
    pub(crate) compute: Option<(u32, u32)>,
}

impl Candidate {
    fn usable(&self) -> Result<(), String> {
        if self.api < vk::API_VERSION_1_1 {
            return Err(format!("Vulkan {}, needs 1.1", version(self.api)));
        }
        if self.compute.is_none() {
            return Err("no compute queue".into());
        }
        Ok(())
    }

    fn label(&self) -> String {
        match self.usable() {
            Ok(()) => format!("{} ({})", self.name, kind_name(self.kind)),
            Err(why) => format!("{} ({}; unusable: {why})", self.name, kind_name(self.kind)),
        }
    }
}

/// Preference among device kinds: lower is better.
pub(crate) fn rank(kind: vk::PhysicalDeviceType) -> u32 {
    match kind {
        vk::PhysicalDeviceType::DISCRETE_GPU => 0,
        vk::PhysicalDeviceType::INTEGRATED_GPU => 1,
        vk::PhysicalDeviceType::VIRTUAL_GPU => 2,
        vk::PhysicalDeviceType::CPU => 4,
        _ => 3,
    }
}

/// The kind of device, in words.
pub(crate) fn kind_name(kind: vk::PhysicalDeviceType) -> &'static str {
    match kind {
        vk::PhysicalDeviceType::DISCRETE_GPU => "discrete GPU",
        vk::PhysicalDeviceType::INTEGRATED_GPU => "integrated GPU",
        vk::PhysicalDeviceType::VIRTUAL_GPU => "virtual GPU",
        vk::PhysicalDeviceType::CPU => "CPU",
        _ => "other",
    }
}

/// The device to use: the first usable one whose name contains `wanted` (ignoring case), or
/// else the usable one of the best kind (the first of equals).
pub(crate) fn choose(cands: &[Candidate], wanted: Option<&str>) -> Result<usize, VulkanError> {
    let list = || {
        cands
            .iter()
            .map(Candidate::label)
            .collect::<Vec<_>>()
            .join(", ")
    };
    if cands.is_empty() {
        return Err(VulkanError::NoDevice(
            "the Vulkan loader lists no physical device (Debian: apt-get install \
             mesa-vulkan-drivers for the lavapipe CPU driver)"
                .into(),
        ));
    }
    if let Some(w) = wanted.map(str::trim).filter(|w| !w.is_empty()) {
        let key = w.to_lowercase();
        let matching: Vec<usize> = (0..cands.len())
            .filter(|&i| cands[i].name.to_lowercase().contains(&key))
            .collect();
        return match matching.iter().find(|&&i| cands[i].usable().is_ok()) {
            Some(&i) => Ok(i),
            None if !matching.is_empty() => Err(VulkanError::NoDevice(format!(
                "the devices matching {w:?} ({DEVICE_ENV}) cannot be used: {}",
                matching
                    .iter()
                    .map(|&i| cands[i].label())
                    .collect::<Vec<_>>()
                    .join(", ")
            ))),
            None => Err(VulkanError::DeviceNotFound {
                wanted: w.to_string(),
                available: list(),
            }),
        };
    }
    (0..cands.len())
        .filter(|&i| cands[i].usable().is_ok())
        .min_by_key(|&i| (rank(cands[i].kind), i))
        .ok_or_else(|| {
            VulkanError::NoDevice(format!(
                "no device offers Vulkan 1.1 and compute: {}",
                list()
            ))
        })
}

/// The queue family to use: compute with timestamps first, else the first with compute.
pub(crate) fn pick_family(families: &[vk::QueueFamilyProperties]) -> Option<(u32, u32)> {
    let compute = |f: &&vk::QueueFamilyProperties| {
        f.queue_flags.contains(vk::QueueFlags::COMPUTE) && f.queue_count > 0
    };
    let with_ts = families
        .iter()
        .enumerate()
        .find(|(_, f)| compute(f) && f.timestamp_valid_bits > 0);
    with_ts
        .or_else(|| families.iter().enumerate().find(|(_, f)| compute(f)))
        .map(|(i, f)| (i as u32, f.timestamp_valid_bits))
}

/// The limits the backend checks before it dispatches.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Limits {
    pub(crate) max_storage_range: u64,
    pub(crate) max_uniform_range: u64,
    pub(crate) max_group_count: [u32; 3],
    pub(crate) max_group_size: [u32; 3],
    pub(crate) max_group_invocations: u32,
    pub(crate) max_shared_memory: u32,
    pub(crate) max_allocation: u64,
    pub(crate) max_storage_buffers: u32,
    pub(crate) max_uniform_buffers: u32,
}

/// What a device is, in words.
#[derive(Clone, Debug)]
pub(crate) struct Info {
    pub(crate) name: String,
    pub(crate) kind: vk::PhysicalDeviceType,
    pub(crate) driver: String,
    pub(crate) api: u32,
}

impl Info {
    pub(crate) fn describe(&self) -> String {
        format!(
            "{} ({}, {}, Vulkan {})",
            self.name,
            kind_name(self.kind),
            self.driver,
            version(self.api)
        )
    }
}

/// Enumerate the physical devices with what [`choose`] needs.
fn candidates(inst: &Instance) -> Result<Vec<(vk::PhysicalDevice, Candidate)>, VulkanError> {
    // SAFETY: plain queries on a valid instance.
    unsafe {
        let pds = inst
            .instance
            .enumerate_physical_devices()
            .map_err(vk_error("vkEnumeratePhysicalDevices"))?;
        Ok(pds
            .into_iter()
            .map(|pd| {
                let p = inst.instance.get_physical_device_properties(pd);
                let families = inst
                    .instance
                    .get_physical_device_queue_family_properties(pd);
                let name = p
                    .device_name_as_c_str()
                    .map(|c| c.to_string_lossy().into_owned())
                    .unwrap_or_else(|_| "unnamed device".into());
                (
                    pd,
                    Candidate {
                        name,
                        kind: p.device_type,
                        api: p.api_version,
                        compute: pick_family(&families),
                    },
                )
            })
            .collect())
    }
}

/// The device [`choose`] picks for `wanted` (the caller reads `FBS_VULKAN_DEVICE`).
fn select(
    inst: &Instance,
    wanted: Option<&str>,
) -> Result<(vk::PhysicalDevice, Candidate), VulkanError> {
    let mut c = candidates(inst)?;
    let list: Vec<Candidate> = c.iter().map(|(_, c)| c.clone()).collect();
    let i = choose(&list, wanted)?;
    Ok(c.swap_remove(i))
}

/// Name, kind, driver and API version of a physical device.
fn info(inst: &Instance, pd: vk::PhysicalDevice, cand: &Candidate) -> Info {
    // SAFETY: plain queries on a valid physical device.
    let driver = unsafe {
        let exts = inst
            .instance
            .enumerate_device_extension_properties(pd)
            .unwrap_or_default();
        let core12 = inst.api >= vk::API_VERSION_1_2 && cand.api >= vk::API_VERSION_1_2;
        if core12 || has_extension(&exts, ash::khr::driver_properties::NAME) {
            let mut d = vk::PhysicalDeviceDriverProperties::default();
            let mut p2 = vk::PhysicalDeviceProperties2::default().push_next(&mut d);
            inst.instance.get_physical_device_properties2(pd, &mut p2);
            let name = d
                .driver_name_as_c_str()
                .map(|c| c.to_string_lossy().into_owned());
            let info = d
                .driver_info_as_c_str()
                .map(|c| c.to_string_lossy().into_owned());
            match (name, info) {
                (Ok(n), Ok(i)) if !i.is_empty() => format!("{n} {i}"),
                (Ok(n), _) if !n.is_empty() => n,
                _ => "unknown driver".into(),
            }
        } else {
            "unknown driver".into()
        }
    };
    Info {
        name: cand.name.clone(),
        kind: cand.kind,
        driver,
        api: cand.api,
    }
}

/// The device a caster would use, described; creates an instance without validation and no
/// logical device.
pub(crate) fn describe(wanted: Option<&str>) -> Result<String, VulkanError> {
    let inst = Instance::new(false)?;
    let (pd, cand) = select(&inst, wanted)?;
    Ok(info(&inst, pd, &cand).describe())
}

/// Timestamp support of the chosen queue.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Timestamps {
    /// Nanoseconds per tick.
    pub(crate) period_ns: f64,
    /// Valid bits of a timestamp value.
    pub(crate) mask: u64,
}

/// The logical device and everything known about it. Field order matters for `Drop`: the
/// device is destroyed in `drop`, the instance after it.
pub(crate) struct Gpu {
    pub(crate) device: ash::Device,
    pub(crate) queue: vk::Queue,
    pub(crate) family: u32,
    pub(crate) info: Info,
    pub(crate) limits: Limits,
    pub(crate) memory: Table,
    pub(crate) timestamps: Option<Timestamps>,
    /// Whether `shaderZeroInitializeWorkgroupMemory` is enabled.
    pub(crate) zero_init_workgroup: bool,
    /// Whether `robustBufferAccess2` is enabled (the driver bounds every buffer access).
    pub(crate) robust_buffers: bool,
    /// Use staging buffers even where memory could be mapped directly.
    pub(crate) force_staging: bool,
    pub(crate) instance: Instance,
}

/// Whether the device offers `shaderZeroInitializeWorkgroupMemory`, and whether that needs
/// the extension (before Vulkan 1.3).
fn zero_init_support(inst: &Instance, pd: vk::PhysicalDevice, cand: &Candidate) -> Option<bool> {
    let core = inst.api >= vk::API_VERSION_1_3 && cand.api >= vk::API_VERSION_1_3;
    let ext_name = ash::khr::zero_initialize_workgroup_memory::NAME;
    // SAFETY: plain queries; the feature struct is valid for a 1.3 device or with the
    // extension supported.
    unsafe {
        let ext = !core
            && inst
                .instance
                .enumerate_device_extension_properties(pd)
                .is_ok_and(|e| has_extension(&e, ext_name));
        if !core && !ext {
            return None;
        }
        let mut z = vk::PhysicalDeviceZeroInitializeWorkgroupMemoryFeatures::default();
        let mut f2 = vk::PhysicalDeviceFeatures2::default().push_next(&mut z);
        inst.instance.get_physical_device_features2(pd, &mut f2);
        (z.shader_zero_initialize_workgroup_memory == vk::TRUE).then_some(!core)
    }
}

/// Whether the device offers `robustBufferAccess` and, through `VK_EXT_robustness2`,
/// `robustBufferAccess2`.
fn robust_buffer_support(inst: &Instance, pd: vk::PhysicalDevice) -> bool {
    // SAFETY: plain queries; the robustness2 feature struct is only chained where the
    // extension is supported.
    unsafe {
        let ext = inst
            .instance
            .enumerate_device_extension_properties(pd)
            .is_ok_and(|e| has_extension(&e, ash::ext::robustness2::NAME));
        if !ext {
            return false;
        }
        let mut r = vk::PhysicalDeviceRobustness2FeaturesEXT::default();
        let mut f2 = vk::PhysicalDeviceFeatures2::default().push_next(&mut r);
        inst.instance.get_physical_device_features2(pd, &mut f2);
        f2.features.robust_buffer_access == vk::TRUE && r.robust_buffer_access2 == vk::TRUE
    }
}

impl Gpu {
    /// Create the instance, choose the device and open it with one compute queue.
    /// `zero_init`: None uses the driver's workgroup zero-init where offered; Some(true)
    /// requires it; Some(false) never uses it. `robust`: the same for `robustBufferAccess2`.
    pub(crate) fn open(
        validate: bool,
        wanted: Option<&str>,
        zero_init: Option<bool>,
        robust: Option<bool>,
    ) -> Result<Gpu, VulkanError> {
        let inst = Instance::new(validate)?;
        let (pd, cand) = select(&inst, wanted)?;
        let info = info(&inst, pd, &cand);
        let (family, ts_bits) = cand
            .compute
            .ok_or_else(|| VulkanError::NoDevice("no compute queue".into()))?;
        // SAFETY: plain queries on a valid physical device.
        let (props, maint3, mem) = unsafe {
            let mut m3 = vk::PhysicalDeviceMaintenance3Properties::default();
            let mut p2 = vk::PhysicalDeviceProperties2::default().push_next(&mut m3);
            inst.instance.get_physical_device_properties2(pd, &mut p2);
            let props = p2.properties;
            let max_alloc = m3.max_memory_allocation_size;
            (
                props,
                max_alloc,
                inst.instance.get_physical_device_memory_properties(pd),
            )
        };
        let l = &props.limits;
        let limits = Limits {
            max_storage_range: l.max_storage_buffer_range as u64,
            max_uniform_range: l.max_uniform_buffer_range as u64,
            max_group_count: l.max_compute_work_group_count,
            max_group_size: l.max_compute_work_group_size,
            max_group_invocations: l.max_compute_work_group_invocations,
            max_shared_memory: l.max_compute_shared_memory_size,
            max_allocation: if maint3 > 0 { maint3 } else { u64::MAX },
            max_storage_buffers: l
                .max_per_stage_descriptor_storage_buffers
                .min(l.max_descriptor_set_storage_buffers),
            max_uniform_buffers: l
                .max_per_stage_descriptor_uniform_buffers
                .min(l.max_descriptor_set_uniform_buffers),
        };
        let timestamps = (l.timestamp_period > 0.0 && ts_bits > 0).then(|| Timestamps {
            period_ns: l.timestamp_period as f64,
            mask: if ts_bits >= 64 {
                u64::MAX
            } else {
                (1u64 << ts_bits) - 1
            },
        });
        let priorities = [1.0f32];
        let queues = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(family)
            .queue_priorities(&priorities)];
        let robust = match (robust, robust_buffer_support(&inst, pd)) {
            (Some(false), _) => false,
            (Some(true), false) => {
                return Err(VulkanError::Unsupported {
                    device: info.name.clone(),
                    reason: "no robustBufferAccess2 (bounds checks by the driver were requested)"
                        .into(),
                })
            }
            (_, support) => support,
        };
        let features = vk::PhysicalDeviceFeatures::default().robust_buffer_access(robust);
        let mut r2 =
            vk::PhysicalDeviceRobustness2FeaturesEXT::default().robust_buffer_access2(true);
        let zero_init = match (zero_init, zero_init_support(&inst, pd, &cand)) {
            (Some(false), _) => None,
            (Some(true), None) => {
                return Err(VulkanError::Unsupported {
                    device: info.name.clone(),
                    reason: "no shaderZeroInitializeWorkgroupMemory (native workgroup zero-init \
                             was requested)"
                        .into(),
                })
            }
            (_, support) => support,
        };
        let mut z = vk::PhysicalDeviceZeroInitializeWorkgroupMemoryFeatures::default()
            .shader_zero_initialize_workgroup_memory(true);
        let mut extensions = Vec::new();
        if zero_init == Some(true) {
            extensions.push(ash::khr::zero_initialize_workgroup_memory::NAME.as_ptr());
        }
        if robust {
            extensions.push(ash::ext::robustness2::NAME.as_ptr());
        }
        let mut dinfo = vk::DeviceCreateInfo::default()
            .queue_create_infos(&queues)
            .enabled_features(&features)
            .enabled_extension_names(&extensions);
        if zero_init.is_some() {
            dinfo = dinfo.push_next(&mut z);
        }
        if robust {
            dinfo = dinfo.push_next(&mut r2);
        }
        // SAFETY: valid physical device and create info.
        let device =
            unsafe { inst.instance.create_device(pd, &dinfo, None) }.map_err(|e| match e {
                vk::Result::ERROR_FEATURE_NOT_PRESENT | vk::Result::ERROR_EXTENSION_NOT_PRESENT => {
                    VulkanError::Unsupported {
                        device: info.name.clone(),
                        reason: format!("vkCreateDevice: {e}"),
                    }
                }
                e => vk_error("vkCreateDevice")(e),
            })?;
        // SAFETY: the family and index were requested above.
        let queue = unsafe { device.get_device_queue(family, 0) };
        Ok(Gpu {
            device,
            queue,
            family,
            info,
            limits,
            memory: Table::new(&mem),
            timestamps,
            zero_init_workgroup: zero_init.is_some(),
            robust_buffers: robust,
            force_staging: false,
            instance: inst,
        })
    }
}

impl Drop for Gpu {
    fn drop(&mut self) {
        // SAFETY: the owner destroyed every object made from the device and waited for it to
        // be idle; nothing uses the device after this.
        unsafe {
            let _ = self.device.device_wait_idle();
            self.device.destroy_device(None);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(name: &str, kind: vk::PhysicalDeviceType, api: u32, compute: bool) -> Candidate {
        Candidate {
            name: name.into(),
            kind,
            api,
            compute: compute.then_some((0, 64)),
        }
    }

    use vk::PhysicalDeviceType as T;
    const V11: u32 = vk::API_VERSION_1_1;

    #[test]
    fn prefers_discrete_then_integrated_then_virtual_then_cpu() {
        let l = vec![
            c("llvmpipe (LLVM 15)", T::CPU, vk::API_VERSION_1_3, true),
            c("virgl", T::VIRTUAL_GPU, V11, true),
            c("Intel(R) UHD 630", T::INTEGRATED_GPU, V11, true),
            c("NVIDIA GeForce RTX 4090", T::DISCRETE_GPU, V11, true),
        ];
        assert_eq!(choose(&l, None).unwrap(), 3);
        assert_eq!(choose(&l[..3], None).unwrap(), 2);
        assert_eq!(choose(&l[..2], None).unwrap(), 1);
        assert_eq!(choose(&l[..1], None).unwrap(), 0);
        // Empty or blank wanted means no preference.
        assert_eq!(choose(&l, Some("  ")).unwrap(), 3);
    }

    #[test]
    fn picks_by_name_ignoring_case() {
        let l = vec![
            c("NVIDIA GeForce RTX 4090", T::DISCRETE_GPU, V11, true),
            c("llvmpipe (LLVM 15)", T::CPU, V11, true),
        ];
        assert_eq!(choose(&l, Some("LLVMPIPE")).unwrap(), 1);
        match choose(&l, Some("radeon")) {
            Err(VulkanError::DeviceNotFound { wanted, available }) => {
                assert_eq!(wanted, "radeon");
                assert!(available.contains("llvmpipe") && available.contains("RTX 4090"));
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn skips_unusable_devices() {
        let l = vec![
            c("old GPU", T::DISCRETE_GPU, vk::API_VERSION_1_0, true),
            c("no compute", T::DISCRETE_GPU, V11, false),
            c("llvmpipe", T::CPU, V11, true),
        ];
        assert_eq!(choose(&l, None).unwrap(), 2);
        let e = choose(&l, Some("old")).unwrap_err().to_string();
        assert!(e.contains("needs 1.1"), "{e}");
        let e = choose(&l[..2], None).unwrap_err().to_string();
        assert!(
            e.contains("no compute queue") && e.contains("Vulkan 1.0.0"),
            "{e}"
        );
        assert!(matches!(choose(&[], None), Err(VulkanError::NoDevice(_))));
    }

    #[test]
    fn queue_family_prefers_timestamps() {
        let f = |flags: vk::QueueFlags, ts: u32| vk::QueueFamilyProperties {
            queue_flags: flags,
            queue_count: 1,
            timestamp_valid_bits: ts,
            ..Default::default()
        };
        let fams = [
            f(vk::QueueFlags::TRANSFER, 64),
            f(vk::QueueFlags::COMPUTE, 0),
            f(vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE, 36),
        ];
        assert_eq!(pick_family(&fams), Some((2, 36)));
        assert_eq!(pick_family(&fams[..2]), Some((1, 0)));
        assert_eq!(pick_family(&fams[..1]), None);
    }
}

/// The messenger really records what the layer says (these need a device and the layer).
#[cfg(test)]
mod validation_tests {
    use super::*;

    #[test]
    fn messenger_records_layer_errors() {
        let gpu =
            Gpu::open(true, None, None, None).expect("a Vulkan device with the validation layer");
        assert!(gpu.instance.validating());
        assert_eq!(
            gpu.instance.messages.error_count(),
            0,
            "{:?}",
            gpu.instance.messages.all()
        );
        // A real mistake the layer must catch: a buffer with no usage flags.
        let info = vk::BufferCreateInfo::default()
            .size(64)
            .usage(vk::BufferUsageFlags::empty())
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        // SAFETY: an invalid-usage call the validation layer reports; the driver creates a
        // plain buffer, destroyed right away.
        unsafe {
            if let Ok(b) = gpu.device.create_buffer(&info, None) {
                gpu.device.destroy_buffer(b, None);
            }
        }
        let all = gpu.instance.messages.all();
        assert!(gpu.instance.messages.error_count() >= 1, "{all:?}");
        assert!(
            all.iter()
                .any(|m| m.starts_with("error (validation)") && m.contains("usage")),
            "{all:?}"
        );
        // And a message submitted through debug utils arrives as written.
        let (du, _) = gpu.instance.debug.as_ref().unwrap();
        let data = vk::DebugUtilsMessengerCallbackDataEXT::default()
            .message_id_name(c"fbs-test")
            .message(c"hello from the test");
        // SAFETY: valid instance and callback data.
        unsafe {
            du.submit_debug_utils_message(
                vk::DebugUtilsMessageSeverityFlagsEXT::WARNING,
                vk::DebugUtilsMessageTypeFlagsEXT::GENERAL,
                &data,
            )
        };
        let last = gpu.instance.messages.all().pop().unwrap();
        assert_eq!(last, "warning (general) fbs-test: hello from the test");
        assert!(gpu.instance.messages.since(all.len()).len() == 1);
    }

    #[test]
    fn without_validation_nothing_is_recorded() {
        let gpu = Gpu::open(false, None, None, None).expect("a Vulkan device");
        assert!(!gpu.instance.validating());
        assert!(gpu.instance.messages.all().is_empty());
    }
}
