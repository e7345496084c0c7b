//! [`CoverageField`] for [`GpuField`]: each query is a recording with this
//! field alone in it, so a field gives the same bits alone as batched with
//! others on its context.

use std::sync::Arc;

use super::field::{GpuField, READ_PIECE};
use crate::error::Error;
use crate::field::{AgentView, Backend, BackendInfo, Ball, CoverageField, StepTerms, SubdomainSum};
use crate::model::clutter::Clutter;
use crate::model::grid::Grid;
use crate::model::quadrature::Quadrature;
use crate::model::sensing::Sensor;

impl CoverageField for GpuField {
    fn info(&self) -> BackendInfo {
        BackendInfo {
            backend: Backend::Gpu,
            adapter: self.context().adapter().label(),
        }
    }

    fn grid(&self) -> &Grid {
        &self.host.grid
    }

    fn quadrature(&self) -> Quadrature {
        self.host.quadrature
    }

    fn set_quadrature(&mut self, q: Quadrature) {
        self.host.quadrature = q;
    }

    fn set_clutter(&mut self, clutter: Option<Arc<Clutter>>) -> Result<(), Error> {
        self.set_clutter_now(clutter)
    }

    fn local_terms(&mut self, views: &[AgentView]) -> Result<StepTerms, Error> {
        self.alone(
            |f, rec| f.encode_local_terms(rec, views),
            |f, out, t| f.collect_local_terms(out, t),
        )
    }

    fn deposit(&mut self, sensors: &[Sensor], dt: f64) -> Result<(), Error> {
        self.record_deposit(sensors, dt)
    }

    fn recompute_error(&mut self) -> Result<f64, Error> {
        self.recompute_error_now()
    }

    fn subdomain_sums(&mut self, balls: &[Ball]) -> Result<Vec<SubdomainSum>, Error> {
        self.alone(
            |f, rec| f.encode_subdomain_sums(rec, balls),
            |f, out, t| f.collect_subdomain_sums(out, t),
        )
    }

    fn orientation_scores(
        &mut self,
        sensor: &Sensor,
        balls: &[Ball],
        candidates: &[(f64, f64)],
    ) -> Result<Vec<f64>, Error> {
        self.alone(
            |f, rec| f.encode_orientation_scores(rec, sensor, balls, candidates),
            |f, out, t| f.collect_orientation_scores(out, t),
        )
    }

    fn voronoi_moments(
        &mut self,
        sites: &[crate::model::lloyd::Site],
        whole: bool,
    ) -> Result<Vec<crate::model::lloyd::CellMoments>, Error> {
        self.alone(
            |f, rec| f.encode_voronoi_moments(rec, sites, whole),
            |f, out, t| f.collect_voronoi_moments(out, t),
        )
    }

    fn read_field(&mut self) -> Result<Vec<f32>, Error> {
        self.read_field_now(READ_PIECE)
    }
}
