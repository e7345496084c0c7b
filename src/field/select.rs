//! Backend selection for `--backend cpu|gpu|auto`.

use super::cpu::CpuField;
use super::{CoverageField, Grid};
use crate::error::Error;

/// Which backend the user asked for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendKind {
    /// The CPU reference backend.
    Cpu,
    /// Any wgpu adapter, software included.
    Gpu,
    /// A hardware GPU when there is one, else the CPU.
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
        BackendKind::Cpu | BackendKind::Auto => Ok(Box::new(CpuField::new(
            grid,
            target,
            subdomain_side,
            initial,
        ))),
        BackendKind::Gpu => Err(Error::Gpu("this build has no GPU backend yet".into())),
    }
}
