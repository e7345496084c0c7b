//! Adapter discovery and choice. The instance honours wgpu's environment
//! (`WGPU_BACKEND` picks the backends, `WGPU_ADAPTER_NAME` a case-insensitive
//! substring of the adapter name, `WGPU_POWER_PREF=low|high` the preference
//! between integrated and discrete GPUs).

use std::fmt;

use crate::error::Error;

/// What `covsim adapters` prints about one adapter.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AdapterDesc {
    /// Adapter name, e.g. `llvmpipe (LLVM 15.0.6, 256 bits)`.
    pub name: String,
    /// wgpu backend, e.g. `Vulkan`.
    pub backend: String,
    /// Device type: `DiscreteGpu`, `IntegratedGpu`, `VirtualGpu`, `Cpu` or `Other`.
    pub device_type: String,
    /// Driver and driver info.
    pub driver: String,
    /// Whether it is a hardware GPU (what `--backend auto` accepts).
    pub hardware: bool,
}

impl AdapterDesc {
    fn new(info: &wgpu::AdapterInfo) -> AdapterDesc {
        let driver = match (info.driver.is_empty(), info.driver_info.is_empty()) {
            (false, false) => format!("{} {}", info.driver, info.driver_info),
            (false, true) => info.driver.clone(),
            (true, false) => info.driver_info.clone(),
            (true, true) => String::new(),
        };
        AdapterDesc {
            name: info.name.clone(),
            backend: format!("{:?}", info.backend),
            device_type: format!("{:?}", info.device_type),
            driver,
            hardware: is_hardware(info.device_type),
        }
    }

    /// `name [Backend]`, the form `summary.json` records.
    pub fn label(&self) -> String {
        format!("{} [{}]", self.name, self.backend)
    }
}

impl fmt::Display for AdapterDesc {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} [{}] {}", self.name, self.backend, self.device_type)?;
        if !self.driver.is_empty() {
            write!(f, " ({})", self.driver)?;
        }
        Ok(())
    }
}

/// Which adapters a GPU field may run on.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct AdapterSelector {
    /// Only a hardware GPU (discrete, integrated or virtual), never a CPU
    /// adapter such as llvmpipe: `--backend auto`. `false`: any adapter,
    /// software included: `--backend gpu`.
    pub hardware_only: bool,
    /// A case-insensitive substring of the adapter name; `None` reads
    /// `WGPU_ADAPTER_NAME`.
    pub name: Option<String>,
}

impl AdapterSelector {
    /// Any adapter, software included (`--backend gpu`).
    pub fn any() -> AdapterSelector {
        AdapterSelector::default()
    }

    /// A hardware GPU only (`--backend auto`).
    pub fn hardware_only() -> AdapterSelector {
        AdapterSelector {
            hardware_only: true,
            name: None,
        }
    }

    fn wanted_name(&self) -> Option<String> {
        self.name
            .clone()
            .or_else(|| std::env::var("WGPU_ADAPTER_NAME").ok())
            .map(|s| s.to_lowercase())
            .filter(|s| !s.is_empty())
    }
}

fn is_hardware(t: wgpu::DeviceType) -> bool {
    matches!(
        t,
        wgpu::DeviceType::DiscreteGpu
            | wgpu::DeviceType::IntegratedGpu
            | wgpu::DeviceType::VirtualGpu
    )
}

/// The instance of wgpu's environment (`WGPU_BACKEND` and friends).
pub(crate) fn instance() -> wgpu::Instance {
    wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env())
}

fn enumerate(instance: &wgpu::Instance) -> Vec<wgpu::Adapter> {
    pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()))
}

/// Every adapter wgpu sees under the current environment (for `covsim adapters`).
pub fn list_adapters() -> Vec<AdapterDesc> {
    enumerate(&instance())
        .iter()
        .map(|a| AdapterDesc::new(&a.get_info()))
        .collect()
}

/// Preference rank (lower is better).
fn rank(info: &wgpu::AdapterInfo, low_power: bool) -> (u8, u8) {
    let t = match info.device_type {
        wgpu::DeviceType::DiscreteGpu if !low_power => 0,
        wgpu::DeviceType::IntegratedGpu if low_power => 0,
        wgpu::DeviceType::DiscreteGpu | wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    };
    let b = match info.backend {
        wgpu::Backend::Vulkan | wgpu::Backend::Metal | wgpu::Backend::Dx12 => 0,
        wgpu::Backend::Gl => 1,
        _ => 2,
    };
    (t, b)
}

/// The adapter `sel` picks, with its instance; an [`Error::Gpu`] naming the
/// adapters seen when none fits.
pub(crate) fn select(sel: &AdapterSelector) -> Result<(wgpu::Instance, wgpu::Adapter), Error> {
    let instance = instance();
    let all = enumerate(&instance);
    let name = sel.wanted_name();
    let low_power = wgpu::PowerPreference::from_env() == Some(wgpu::PowerPreference::LowPower);
    let best = all
        .iter()
        .filter(|a| {
            let info = a.get_info();
            // The noop backend is never a real device.
            info.backend != wgpu::Backend::Noop
                && (!sel.hardware_only || is_hardware(info.device_type))
                && name
                    .as_ref()
                    .is_none_or(|n| info.name.to_lowercase().contains(n.as_str()))
        })
        .min_by_key(|a| rank(&a.get_info(), low_power))
        .cloned();
    match best {
        Some(a) => Ok((instance, a)),
        None => {
            let mut want = String::from(if sel.hardware_only {
                "a hardware GPU adapter"
            } else {
                "a wgpu adapter"
            });
            if let Some(n) = &name {
                want.push_str(&format!(" whose name contains {n:?}"));
            }
            if let Ok(b) = std::env::var("WGPU_BACKEND") {
                want.push_str(&format!(" on WGPU_BACKEND={b}"));
            }
            let seen: Vec<String> = all
                .iter()
                .map(|a| AdapterDesc::new(&a.get_info()).to_string())
                .collect();
            let seen = if seen.is_empty() {
                "none".to_string()
            } else {
                seen.join("; ")
            };
            Err(Error::Gpu(format!(
                "no adapter fits: wanted {want}; adapters seen: {seen}"
            )))
        }
    }
}

/// The adapter `sel` would pick, without opening a device (for `--backend auto`).
pub fn probe(sel: &AdapterSelector) -> Result<AdapterDesc, Error> {
    select(sel).map(|(_, a)| AdapterDesc::new(&a.get_info()))
}

pub(crate) fn describe(a: &wgpu::Adapter) -> AdapterDesc {
    AdapterDesc::new(&a.get_info())
}
