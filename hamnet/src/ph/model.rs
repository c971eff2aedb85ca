//! The pH systems a scenario can name, as one enum: the simulator's inner loop calls
//! through a `match` that the compiler inlines, instead of a virtual call per stage.

use super::{
    ConstantStructure, ExpressionPh, HessianBounds, Jets, LinearPh, Pendulum, PortHamiltonian,
    Series, StateLabel,
};
use nalgebra::DMatrix;

// A model exists once per run, never in bulk: the size difference does not matter.
#[allow(clippy::large_enum_variant)]
/// A pH system named by a scenario, as plant Σ1 or controller Σ2.
#[derive(Debug, Clone, PartialEq)]
pub enum Model {
    /// The damped pendulum.
    Pendulum(Pendulum),
    /// A linear pH system H = ½xᵀMx with constant J, R, G.
    Linear(LinearPh),
    /// A pH system with constant J, R, G and H given as an expression.
    Expression(ExpressionPh),
}

macro_rules! each {
    ($self:ident, $s:ident => $e:expr) => {
        match $self {
            Model::Pendulum($s) => $e,
            Model::Linear($s) => $e,
            Model::Expression($s) => $e,
        }
    };
}

impl PortHamiltonian for Model {
    fn state_dim(&self) -> usize {
        each!(self, s => s.state_dim())
    }
    fn hessian_bounds_in(&self, b: &super::StateBox) -> super::HessianBounds {
        each!(self, s => s.hessian_bounds_in(b))
    }
    fn level_inside(&self, b: &super::StateBox) -> Option<f64> {
        each!(self, s => s.level_inside(b))
    }
    fn region_axis(&self) -> Option<(usize, f64)> {
        each!(self, s => s.region_axis())
    }
    fn only_equilibrium_in(&self, b: &super::StateBox) -> bool {
        each!(self, s => s.only_equilibrium_in(b))
    }
    fn energy_lower_bound(&self) -> Option<f64> {
        each!(self, s => s.energy_lower_bound())
    }
    fn energy_shape(&self) -> super::EnergyShape {
        each!(self, s => s.energy_shape())
    }
    fn port_dim(&self) -> usize {
        each!(self, s => s.port_dim())
    }
    fn name(&self) -> &'static str {
        each!(self, s => s.name())
    }
    #[inline]
    fn hamiltonian(&self, x: &[f64]) -> f64 {
        each!(self, s => s.hamiltonian(x))
    }
    #[inline]
    fn gradient(&self, x: &[f64], out: &mut [f64]) {
        each!(self, s => s.gradient(x, out))
    }
    fn hessian(&self, x: &[f64]) -> DMatrix<f64> {
        each!(self, s => s.hessian(x))
    }
    fn structure(&self, x: &[f64]) -> DMatrix<f64> {
        each!(self, s => s.structure(x))
    }
    fn dissipation(&self, x: &[f64]) -> DMatrix<f64> {
        each!(self, s => s.dissipation(x))
    }
    fn input_matrix(&self, x: &[f64]) -> DMatrix<f64> {
        each!(self, s => s.input_matrix(x))
    }
    fn constant_structure(&self) -> Option<ConstantStructure> {
        each!(self, s => s.constant_structure())
    }
    fn hessian_bounds(&self) -> HessianBounds {
        each!(self, s => s.hessian_bounds())
    }
    fn state_labels(&self) -> Option<Vec<StateLabel>> {
        each!(self, s => s.state_labels())
    }
    fn output_unit(&self) -> &str {
        each!(self, s => s.output_unit())
    }
    fn energy_unit(&self) -> &str {
        each!(self, s => s.energy_unit())
    }
    #[inline]
    fn dynamics(&self, x: &[f64], u: &[f64], dx: &mut [f64]) {
        each!(self, s => s.dynamics(x, u, dx))
    }
    #[inline]
    fn dynamics_and_energy(&self, x: &[f64], u: &[f64], dx: &mut [f64]) -> f64 {
        each!(self, s => s.dynamics_and_energy(x, u, dx))
    }
    #[inline]
    fn output(&self, x: &[f64], y: &mut [f64]) {
        each!(self, s => s.output(x, y))
    }
    fn has_taylor_form(&self) -> bool {
        each!(self, s => s.has_taylor_form())
    }
    fn taylor_coefficient(
        &self,
        k: usize,
        x: &[Series],
        u: &[Series],
        own: &mut Jets,
        dx: &mut [f64],
    ) -> f64 {
        each!(self, s => s.taylor_coefficient(k, x, u, own, dx))
    }
    fn taylor_dynamics(
        &self,
        k: usize,
        x: &[Series],
        u: &[Series],
        own: &mut Jets,
        dx: &mut [f64],
    ) {
        each!(self, s => s.taylor_dynamics(k, x, u, own, dx))
    }
    fn taylor_output(&self, k: usize, x: &[Series], own: &mut Jets, y: &mut [f64]) {
        each!(self, s => s.taylor_output(k, x, own, y))
    }
    #[inline(always)]
    fn taylor_reach(&self, own: &Jets, degree: usize, h: f64) -> f64 {
        each!(self, s => s.taylor_reach(own, degree, h))
    }
}
