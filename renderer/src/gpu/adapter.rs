//! Choosing a graphics adapter: prefer a discrete GPU, accept a CPU rasteriser
//! (Mesa lavapipe), let `DIAPHANE_ADAPTER` override.

use serde::Serialize;

use crate::error::{RenderError, Result};

/// Which adapter to use.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum AdapterChoice {
    /// Best available: discrete > integrated > virtual > CPU > other; Vulkan first.
    Auto,
    /// A CPU rasteriser only (lavapipe, llvmpipe).
    Cpu,
    /// A hardware GPU only.
    Gpu,
    /// The first adapter whose "name (backend)" contains this, case-insensitively.
    Named(String),
}

impl AdapterChoice {
    /// Reads `DIAPHANE_ADAPTER` (`cpu`, `gpu`, `auto` or a name substring).
    pub fn from_env() -> AdapterChoice {
        AdapterChoice::parse(&std::env::var("DIAPHANE_ADAPTER").unwrap_or_default())
    }

    pub fn parse(s: &str) -> AdapterChoice {
        match s.trim().to_ascii_lowercase().as_str() {
            "" | "auto" => AdapterChoice::Auto,
            "cpu" => AdapterChoice::Cpu,
            "gpu" => AdapterChoice::Gpu,
            other => AdapterChoice::Named(other.to_string()),
        }
    }

    fn describe(&self) -> String {
        match self {
            AdapterChoice::Auto => "any adapter".into(),
            AdapterChoice::Cpu => "DIAPHANE_ADAPTER=cpu (a CPU rasteriser)".into(),
            AdapterChoice::Gpu => "DIAPHANE_ADAPTER=gpu (a hardware GPU)".into(),
            AdapterChoice::Named(n) => format!("DIAPHANE_ADAPTER={n:?}"),
        }
    }
}

/// What the manifest and benchmarks record about the adapter.
#[derive(Clone, Debug, Serialize, PartialEq, Eq)]
pub struct AdapterSummary {
    pub name: String,
    pub backend: String,
    pub device_type: String,
    pub driver: String,
    pub driver_info: String,
}

impl AdapterSummary {
    pub fn from_info(info: &wgpu::AdapterInfo) -> AdapterSummary {
        AdapterSummary {
            name: info.name.clone(),
            backend: format!("{:?}", info.backend),
            device_type: format!("{:?}", info.device_type),
            driver: info.driver.clone(),
            driver_info: info.driver_info.clone(),
        }
    }

    pub fn label(&self) -> String {
        format!("{} ({}, {})", self.name, self.backend, self.device_type)
    }
}

fn rank(info: &wgpu::AdapterInfo) -> (u8, u8) {
    use wgpu::{Backend, DeviceType};
    let device = match info.device_type {
        DeviceType::DiscreteGpu => 0,
        DeviceType::IntegratedGpu => 1,
        DeviceType::VirtualGpu => 2,
        DeviceType::Cpu => 3,
        DeviceType::Other => 4,
    };
    let backend = match info.backend {
        Backend::Vulkan => 0,
        Backend::Metal => 1,
        Backend::Dx12 => 2,
        Backend::Gl => 3,
        _ => 4,
    };
    (device, backend)
}

/// The environment variable that turns Mesa's device-selection layer off.
pub const MESA_DEVICE_SELECT_OFF: &str = "NODEVICE_SELECT";

/// Whether [`headless_environment`] would turn Mesa's device-selection layer off: on a
/// machine with no desktop session (no `XDG_RUNTIME_DIR`), unless the user set the
/// switch either way.
///
/// Why: Mesa's implicit Vulkan layer `VK_LAYER_MESA_device_select` picks the desktop's
/// default GPU, and to find it asks libwayland for a display whenever the instance has
/// the Wayland surface extension (wgpu enables it). Without a session libwayland prints
/// "error: XDG_RUNTIME_DIR is invalid or not set in the environment." twice per
/// enumeration — harmless, but it reads as a failure on every command that starts the
/// renderer. Diaphane ranks the adapters itself ([`rank`]), so the layer has nothing
/// to do for it there.
pub fn quiets_device_select(xdg_runtime_dir: Option<&std::ffi::OsStr>, switch: Option<&std::ffi::OsStr>) -> bool {
    xdg_runtime_dir.is_none_or(|d| d.is_empty()) && switch.is_none()
}

/// Prepares the process's environment for headless rendering ([`quiets_device_select`]).
///
/// # Safety
/// It sets an environment variable: call it at the start of `main`, before any other
/// thread exists (`std::env::set_var`'s contract).
pub unsafe fn headless_environment() {
    let dir = std::env::var_os("XDG_RUNTIME_DIR");
    let switch = std::env::var_os(MESA_DEVICE_SELECT_OFF);
    if quiets_device_select(dir.as_deref(), switch.as_deref()) {
        // SAFETY: the caller promises no other thread runs (this function's contract).
        unsafe { std::env::set_var(MESA_DEVICE_SELECT_OFF, "1") };
    }
}

fn is_cpu(info: &wgpu::AdapterInfo) -> bool {
    let name = info.name.to_ascii_lowercase();
    info.device_type == wgpu::DeviceType::Cpu
        || name.contains("llvmpipe")
        || name.contains("lavapipe")
        || name.contains("softpipe")
}

fn instance() -> wgpu::Instance {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = wgpu::Backends::all().with_env();
    // Validation layers are slow and absent on servers; wgpu's own validation stays on.
    desc.flags = wgpu::InstanceFlags::empty().with_env();
    wgpu::Instance::new(desc)
}

fn enumerate(instance: &wgpu::Instance, backends: wgpu::Backends) -> Vec<wgpu::Adapter> {
    let mut adapters = pollster::block_on(instance.enumerate_adapters(backends));
    adapters.sort_by_key(|a| rank(&a.get_info()));
    adapters
}

/// Every adapter wgpu can see, best first.
pub fn list_adapters() -> Vec<AdapterSummary> {
    enumerate(&instance(), wgpu::Backends::all())
        .iter()
        .map(|a| AdapterSummary::from_info(&a.get_info()))
        .collect()
}

fn matches(choice: &AdapterChoice, info: &wgpu::AdapterInfo) -> bool {
    match choice {
        AdapterChoice::Auto => true,
        AdapterChoice::Cpu => is_cpu(info),
        AdapterChoice::Gpu => !is_cpu(info) && info.device_type != wgpu::DeviceType::Other,
        AdapterChoice::Named(n) => AdapterSummary::from_info(info)
            .label()
            .to_ascii_lowercase()
            .contains(n.as_str()),
    }
}

/// Why an adapter cannot run the peeling pipelines, if it cannot: they render to
/// 32-bit float and integer targets, sample depth textures and run compute passes,
/// which WebGL-class (downlevel) adapters, such as wgpu's OpenGL backend, lack.
pub(crate) fn unsupported(adapter: &wgpu::Adapter) -> Option<String> {
    use wgpu::{TextureFormat as F, TextureUsages as U};
    let caps = adapter.get_downlevel_capabilities();
    if !caps.flags.contains(wgpu::DownlevelFlags::COMPUTE_SHADERS) {
        return Some("no compute shaders".into());
    }
    for (format, usage) in [
        (
            F::Rgba32Float,
            U::RENDER_ATTACHMENT | U::STORAGE_BINDING | U::TEXTURE_BINDING,
        ),
        (F::R32Uint, U::RENDER_ATTACHMENT | U::TEXTURE_BINDING),
        (F::Depth32Float, U::RENDER_ATTACHMENT | U::TEXTURE_BINDING),
    ] {
        if !adapter
            .get_texture_format_features(format)
            .allowed_usages
            .contains(usage)
        {
            return Some(format!("{format:?} cannot be used as {usage:?}"));
        }
    }
    None
}

/// Picks the adapter `choice` asks for. The native backends (Vulkan, Metal, DX12) are
/// asked first; OpenGL only when none of them has a match, because probing EGL on a
/// headless machine is slow and prints warnings.
pub(crate) fn choose(choice: &AdapterChoice) -> Result<(wgpu::Instance, wgpu::Adapter)> {
    let instance = instance();
    let native = wgpu::Backends::VULKAN | wgpu::Backends::METAL | wgpu::Backends::DX12;
    let mut found = Vec::new();
    for backends in [native, wgpu::Backends::GL] {
        for a in enumerate(&instance, backends) {
            let label = AdapterSummary::from_info(&a.get_info()).label();
            match unsupported(&a) {
                Some(why) => found.push(format!("{label} [unusable: {why}]")),
                None if matches(choice, &a.get_info()) => return Ok((instance, a)),
                None => found.push(label),
            }
        }
    }
    Err(RenderError::NoAdapter {
        wanted: choice.describe(),
        found,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mesas_device_select_is_quieted_only_without_a_session_and_a_choice() {
        use std::ffi::OsStr;
        assert!(quiets_device_select(None, None));
        assert!(quiets_device_select(Some(OsStr::new("")), None));
        assert!(!quiets_device_select(Some(OsStr::new("/run/user/1000")), None));
        // The user's own setting wins, whatever it is.
        assert!(!quiets_device_select(None, Some(OsStr::new("0"))));
        assert!(!quiets_device_select(None, Some(OsStr::new("1"))));
    }

    #[test]
    fn choices_parse() {
        assert_eq!(AdapterChoice::parse(""), AdapterChoice::Auto);
        assert_eq!(AdapterChoice::parse(" CPU "), AdapterChoice::Cpu);
        assert_eq!(AdapterChoice::parse("gpu"), AdapterChoice::Gpu);
        assert_eq!(AdapterChoice::parse("NVIDIA"), AdapterChoice::Named("nvidia".into()));
    }

    #[test]
    fn a_missing_adapter_names_what_was_found_and_how_to_get_one() {
        let e = choose(&AdapterChoice::Named("no such adapter 1234".into()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("no such adapter 1234"), "{e}");
        assert!(e.contains("mesa-vulkan-drivers"), "{e}");
        assert!(e.contains("Found:"), "{e}");
    }
}
