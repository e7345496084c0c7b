//! Backend selection for `--backend cpu|gpu|auto`.

use super::cpu::CpuField;
use super::gpu::{probe, AdapterSelector, GpuField};
use super::{CoverageField, Grid};
use crate::error::Error;

/// Which backend the user asked for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendKind {
    /// The CPU reference backend.
    Cpu,
    /// Any wgpu adapter, software included (honours `WGPU_BACKEND`,
    /// `WGPU_ADAPTER_NAME`).
    Gpu,
    /// A hardware GPU when there is one, else the CPU (said on stderr).
    Auto,
}

/// Open the field backend `kind` on `grid`.
pub fn open_backend(
    kind: BackendKind,
    grid: Grid,
    target: f64,
    subdomain_side: usize,
    initial: Option<Vec<f32>>,
) -> Result<Box<dyn CoverageField>, Error> {
    match kind {
        BackendKind::Cpu => Ok(Box::new(CpuField::new(
            grid,
            target,
            subdomain_side,
            initial,
        )?)),
        BackendKind::Gpu => Ok(Box::new(GpuField::new(
            grid,
            target,
            subdomain_side,
            initial,
            &AdapterSelector::any(),
        )?)),
        BackendKind::Auto => {
            let hw = AdapterSelector::hardware_only();
            let why = match probe(&hw) {
                Ok(_) => {
                    match GpuField::new(grid.clone(), target, subdomain_side, initial.clone(), &hw)
                    {
                        Ok(f) => return Ok(Box::new(f)),
                        Err(e) => e.to_string(),
                    }
                }
                Err(e) => e.to_string(),
            };
            let first = why.lines().next().unwrap_or("no hardware GPU");
            eprintln!("note: --backend auto: using the CPU backend ({first})");
            Ok(Box::new(CpuField::new(
                grid,
                target,
                subdomain_side,
                initial,
            )?))
        }
    }
}
