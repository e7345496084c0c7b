//! Backend selection for `--backend cpu|gpu|auto`.

use super::cpu::CpuField;
use super::gpu::{probe, AdapterSelector, GpuField};
use super::{Backend, CoverageField, Grid};
use std::sync::Arc;

use crate::error::Error;
use crate::model::clutter::Clutter;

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

impl BackendKind {
    /// The request spelled `name`: a [`Backend`]'s name (`cpu`, `gpu`) or
    /// `auto`.
    pub fn parse(name: &str) -> Option<BackendKind> {
        match name {
            "auto" => Some(BackendKind::Auto),
            _ => Backend::parse(name).map(BackendKind::from),
        }
    }
}

impl From<Backend> for BackendKind {
    fn from(b: Backend) -> BackendKind {
        match b {
            Backend::Cpu => BackendKind::Cpu,
            Backend::Gpu => BackendKind::Gpu,
        }
    }
}

/// [`open_backend`] with the scene's obstacles and region (docs/model.md
/// §12; `None` for a scene with neither, which is exactly
/// [`open_backend`]): the backend is opened as `open_backend` opens it,
/// then given the clutter (`CoverageField::set_clutter`), its start field's
/// solid voxels set to 0.
pub fn open_backend_with(
    kind: BackendKind,
    grid: Grid,
    target: f64,
    subdomain_side: usize,
    initial: Option<Vec<f32>>,
    clutter: Option<Arc<Clutter>>,
) -> Result<Box<dyn CoverageField>, Error> {
    let Some(c) = clutter else {
        return open_backend(kind, grid, target, subdomain_side, initial);
    };
    // The solid voxels of the start field are 0 before it is uploaded.
    let initial = initial.map(|mut q| {
        if q.len() == grid.len() {
            c.solid().ones().for_each(|i| q[i] = 0.0);
        }
        q
    });
    let mut f = open_backend(kind, grid, target, subdomain_side, initial)?;
    f.set_clutter(Some(c))?;
    Ok(f)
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
