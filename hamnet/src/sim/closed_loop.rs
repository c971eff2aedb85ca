//! The closed loop of Σ1 and Σ2 with u1 = −y2 (direct, or −ŷ2 held when the actuation is
//! networked) and u2 = ŷ1 (held), plus the
//! quadrature states of the metric. Also the per-process grid step functions that the
//! distributed emulator calls, so that lock-step runs are bit-identical to `grid`.

use super::ode::{rk4_step, OdeWork};
use crate::metrics::{quadrature_rates, Metric, QUADRATURE_STATES};
use crate::ph::{Model, PortHamiltonian};
use crate::scenario::{Scenario, ScenarioError};

/// Sets every value of `x` whose magnitude is below `f64::MIN_POSITIVE` (2.2e-308) to zero
/// (its sign kept). Why: a converging loop's state decays into subnormal numbers, on which
/// x86 arithmetic takes a slow path — measured on the paper's pendulum, the grid ran 3×
/// slower per tick once its state passed 1e-308 (about t = 1100 s), and a state that small
/// is zero in every physical unit. Applied to the states after every step by both steppers
/// (so every process and the in-process reference flush the same way: lock-step stays
/// bit-identical) and after every piece of the piecewise integrators.
pub fn flush_subnormals(x: &mut [f64]) {
    for v in x.iter_mut() {
        if v.abs() < f64::MIN_POSITIVE {
            *v = 0.0f64.copysign(*v);
        }
    }
}

/// Plant side of one grid step: Σ1 and the metric quadratures advance by one RK4 step of
/// dt with u1 and H2 held constant (the plant only knows y2 and H2 at the step start).
#[derive(Debug)]
pub struct PlantStepper {
    plant: Model,
    metric: Metric,
    /// [x1, ISE, IAE, ITAE]
    state: Vec<f64>,
    work: OdeWork,
}

impl PlantStepper {
    /// Σ1 at x1 with the metric's quadratures (ISE, IAE, ITAE) at zero.
    pub fn new(plant: Model, metric: Metric, x1: &[f64]) -> Self {
        let n1 = plant.state_dim();
        let mut state = vec![0.0; n1 + QUADRATURE_STATES];
        state[..n1].copy_from_slice(x1);
        Self {
            plant,
            metric,
            state,
            work: OdeWork::new(n1 + QUADRATURE_STATES),
        }
    }

    /// One RK4 step of `dt` from time `t` with u1 = −y2 and the controller's energy H2
    /// held (H2 matters only when the metric is H).
    pub fn step(&mut self, t: f64, u1: &[f64], h2: f64, dt: f64) {
        // One match per step, not per evaluation: the four evaluations of the step are
        // then direct (inlinable) calls of the concrete model.
        let (state, work, metric) = (&mut self.state, &mut self.work, self.metric);
        match &self.plant {
            Model::Pendulum(p) => plant_step(p, metric, state, work, t, u1, h2, dt),
            Model::Linear(p) => plant_step(p, metric, state, work, t, u1, h2, dt),
            Model::Expression(p) => plant_step(p, metric, state, work, t, u1, h2, dt),
        }
    }

    /// The plant state x1.
    pub fn x1(&self) -> &[f64] {
        &self.state[..self.plant.state_dim()]
    }

    /// (ISE, IAE, ITAE) so far.
    pub fn indices(&self) -> [f64; 3] {
        let n1 = self.plant.state_dim();
        [self.state[n1], self.state[n1 + 1], self.state[n1 + 2]]
    }

    /// The plant output y1 = G1ᵀ∇H1(x1), written into `y1`.
    pub fn output(&self, y1: &mut [f64]) {
        self.plant.output(self.x1(), y1);
    }

    /// The plant model Σ1.
    pub fn system(&self) -> &Model {
        &self.plant
    }
}

/// [`PlantStepper::step`] for a concrete plant model.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn plant_step<P: PortHamiltonian>(
    plant: &P,
    metric: Metric,
    state: &mut [f64],
    work: &mut OdeWork,
    t: f64,
    u1: &[f64],
    h2: f64,
    dt: f64,
) {
    // The plants people run most (two states as the pendulum, one, or four; one port)
    // with their dimensions known at compile time: the models' branches on slice lengths
    // and the bounds checks fold away. The same operations, the same bits.
    match (plant.state_dim(), u1.len()) {
        (2, 1) => plant_step_fixed::<P, 2, 1>(plant, metric, state, work, t, u1, h2, dt),
        (1, 1) => plant_step_fixed::<P, 1, 1>(plant, metric, state, work, t, u1, h2, dt),
        (4, 1) => plant_step_fixed::<P, 4, 1>(plant, metric, state, work, t, u1, h2, dt),
        _ => plant_step_any(plant, metric, state, work, t, u1, h2, dt),
    }
}

/// [`plant_step`] for any dimensions, known at run time.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn plant_step_any<P: PortHamiltonian>(
    plant: &P,
    metric: Metric,
    state: &mut [f64],
    work: &mut OdeWork,
    t: f64,
    u1: &[f64],
    h2: f64,
    dt: f64,
) {
    let n1 = plant.state_dim();
    let mut f = |t: f64, y: &[f64], dy: &mut [f64]| {
        let h1 = plant.dynamics_and_energy(&y[..n1], u1, &mut dy[..n1]);
        let s = metric.value(&y[..n1], h1, h2);
        quadrature_rates(t, s, &mut dy[n1..]);
    };
    rk4_step(&mut f, t, state, dt, work);
    flush_subnormals(&mut state[..n1]);
}

/// [`plant_step`] for N1 states and M ports.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn plant_step_fixed<P: PortHamiltonian, const N1: usize, const M: usize>(
    plant: &P,
    metric: Metric,
    state: &mut [f64],
    work: &mut OdeWork,
    t: f64,
    u1: &[f64],
    h2: f64,
    dt: f64,
) {
    let u1: [f64; M] = u1.try_into().expect("M ports were matched");
    let mut f = |t: f64, y: &[f64], dy: &mut [f64]| {
        let h1 = plant.dynamics_and_energy(&y[..N1], &u1, &mut dy[..N1]);
        let s = metric.value(&y[..N1], h1, h2);
        quadrature_rates(t, s, &mut dy[N1..N1 + QUADRATURE_STATES]);
    };
    rk4_step(&mut f, t, &mut state[..N1 + QUADRATURE_STATES], dt, work);
    flush_subnormals(&mut state[..N1]);
}

/// [`ControllerStepper::step`] for a concrete controller model.
#[inline(always)]
fn controller_step<C: PortHamiltonian>(
    c: &C,
    state: &mut [f64],
    work: &mut OdeWork,
    t: f64,
    u2: &[f64],
    dt: f64,
) {
    // As for the plant: the common controllers (one or two states, one port) with their
    // dimensions known at compile time.
    match (state.len(), u2.len()) {
        (1, 1) => controller_step_fixed::<C, 1, 1>(c, state, work, t, u2, dt),
        (2, 1) => controller_step_fixed::<C, 2, 1>(c, state, work, t, u2, dt),
        _ => controller_step_any(c, state, work, t, u2, dt),
    }
}

/// [`controller_step`] for any dimensions, known at run time.
#[inline(always)]
fn controller_step_any<C: PortHamiltonian>(
    c: &C,
    state: &mut [f64],
    work: &mut OdeWork,
    t: f64,
    u2: &[f64],
    dt: f64,
) {
    let mut f = |_t: f64, y: &[f64], dy: &mut [f64]| c.dynamics(y, u2, dy);
    rk4_step(&mut f, t, state, dt, work);
    flush_subnormals(state);
}

/// [`controller_step`] for N2 states and M ports.
#[inline(always)]
fn controller_step_fixed<C: PortHamiltonian, const N2: usize, const M: usize>(
    c: &C,
    state: &mut [f64],
    work: &mut OdeWork,
    t: f64,
    u2: &[f64],
    dt: f64,
) {
    let u2: [f64; M] = u2.try_into().expect("M ports were matched");
    let mut f = |_t: f64, y: &[f64], dy: &mut [f64]| c.dynamics(&y[..N2], &u2, &mut dy[..N2]);
    rk4_step(&mut f, t, &mut state[..N2], dt, work);
    flush_subnormals(&mut state[..N2]);
}

/// Controller side of one grid step: Σ2 advances by one RK4 step with u2 = ŷ1 held.
#[derive(Debug)]
pub struct ControllerStepper {
    controller: Model,
    state: Vec<f64>,
    work: OdeWork,
}

impl ControllerStepper {
    /// Σ2 at x2.
    pub fn new(controller: Model, x2: &[f64]) -> Self {
        let n2 = controller.state_dim();
        Self {
            controller,
            state: x2.to_vec(),
            work: OdeWork::new(n2),
        }
    }

    /// One RK4 step of `dt` from time `t` with u2 = ŷ1 held.
    pub fn step(&mut self, t: f64, u2: &[f64], dt: f64) {
        let (state, work) = (&mut self.state, &mut self.work);
        match &self.controller {
            Model::Pendulum(c) => controller_step(c, state, work, t, u2, dt),
            Model::Linear(c) => controller_step(c, state, work, t, u2, dt),
            Model::Expression(c) => controller_step(c, state, work, t, u2, dt),
        }
    }

    /// The controller state x2.
    pub fn x2(&self) -> &[f64] {
        &self.state
    }

    /// The controller output y2 = G2ᵀ∇H2(x2), written into `y2`.
    pub fn output(&self, y2: &mut [f64]) {
        self.controller.output(&self.state, y2);
    }

    /// The controller's energy H2(x2).
    pub fn energy(&self) -> f64 {
        self.controller.hamiltonian(&self.state)
    }
}

/// Both systems as one ODE for the exact integrator: y = [x1, x2, ISE, IAE, ITAE].
#[derive(Debug)]
pub struct ClosedLoop {
    /// The plant Σ1.
    pub plant: Model,
    /// The controller Σ2.
    pub controller: Model,
    /// The signal the quadratures integrate.
    pub metric: Metric,
    /// State dimension of Σ1.
    pub n1: usize,
    /// State dimension of Σ2.
    pub n2: usize,
    /// Port dimension (of y1, y2, u1, u2).
    pub m: usize,
    y2: Vec<f64>,
    u1: Vec<f64>,
}

impl ClosedLoop {
    /// The loop of `plant` and `controller` (built from `s`) with the metric `s` names.
    pub fn from_models(
        s: &Scenario,
        plant: Model,
        controller: Model,
    ) -> Result<Self, ScenarioError> {
        let (n1, n2, m) = (plant.state_dim(), controller.state_dim(), plant.port_dim());
        Ok(Self {
            metric: s.metric_for(&plant)?,
            plant,
            controller,
            n1,
            n2,
            m,
            y2: vec![0.0; m],
            u1: vec![0.0; m],
        })
    }

    /// Length of the ODE state: n1 + n2 + 3 quadratures.
    pub fn dim(&self) -> usize {
        self.n1 + self.n2 + QUADRATURE_STATES
    }

    /// ξ̇ and the quadrature rates with u2 = ŷ1 held, and u1 = −y2 (direct) or
    /// u1 = −ŷ2 held (`y2_hat`, networked actuation).
    #[inline]
    pub fn rhs(
        &mut self,
        t: f64,
        y: &[f64],
        y_hat: &[f64],
        y2_hat: Option<&[f64]>,
        dy: &mut [f64],
    ) {
        self.visit(Evaluate {
            t,
            y,
            y_hat,
            y2_hat,
            dy,
        })
    }

    /// Calls `visitor` with the right-hand side typed by the concrete plant and
    /// controller. Why: the integrator's inner loop then calls the models' dynamics
    /// directly (inlined), not through the [`Model`] enum's `match` and an opaque call at
    /// every stage — on the paper's pendulum that dispatch cost as much as the dynamics.
    pub fn visit<V: LoopVisitor>(&mut self, visitor: V) -> V::Output {
        let (n1, n2, metric) = (self.n1, self.n2, self.metric);
        let (y2, u1) = (&mut self.y2[..], &mut self.u1[..]);
        macro_rules! typed {
            ($($p:ident, $c:ident);*) => {
                match (&self.plant, &self.controller) {
                    $((Model::$p(plant), Model::$c(controller)) => visitor.visit(LoopRhs {
                        plant, controller, metric, n1, n2, y2, u1,
                    }),)*
                }
            };
        }
        typed!(
            Pendulum, Linear; Pendulum, Pendulum; Pendulum, Expression;
            Linear, Linear; Linear, Pendulum; Linear, Expression;
            Expression, Linear; Expression, Pendulum; Expression, Expression
        )
    }
}

/// What [`ClosedLoop::visit`] calls with the typed right-hand side.
pub trait LoopVisitor {
    /// What the visit returns.
    type Output;
    /// Uses the right-hand side of the loop of `P` and `C`.
    fn visit<P: PortHamiltonian, C: PortHamiltonian>(self, rhs: LoopRhs<'_, P, C>) -> Self::Output;
}

/// The closed loop's right-hand side for a concrete plant `P` and controller `C`.
pub struct LoopRhs<'a, P, C> {
    plant: &'a P,
    controller: &'a C,
    metric: Metric,
    n1: usize,
    n2: usize,
    y2: &'a mut [f64],
    u1: &'a mut [f64],
}

impl<P: PortHamiltonian, C: PortHamiltonian> LoopRhs<'_, P, C> {
    /// How many leading components of y [`LoopRhs::eval`] reads: ξ = (x1, x2), never the
    /// quadratures after them.
    pub fn reads(&self) -> usize {
        self.n1 + self.n2
    }

    /// (n1, n2, m): the dimensions of x1, x2 and the ports.
    pub fn dims(&self) -> (usize, usize, usize) {
        (self.n1, self.n2, self.y2.len())
    }

    /// The plant Σ1 (for the Taylor steps, which use its series instead of ẋ).
    pub fn plant(&self) -> &P {
        self.plant
    }

    /// The controller Σ2.
    pub fn controller(&self) -> &C {
        self.controller
    }

    /// The signal of the quadratures.
    pub fn metric(&self) -> Metric {
        self.metric
    }

    /// [`LoopRhs::eval`] for the dimensions (N1, N2, M) = [`LoopRhs::dims`], known at
    /// compile time: every slice then has a constant length, so the models' branches on
    /// their lengths and the bounds checks fold away (measured: two thirds of an
    /// evaluation of the paper's loop besides sin/cos were that). The same operations in
    /// the same order as `eval`: the same bits.
    #[inline(always)]
    pub fn eval_fixed<const N1: usize, const N2: usize, const M: usize>(
        &mut self,
        t: f64,
        y: &[f64],
        y_hat: &[f64],
        y2_hat: Option<&[f64]>,
        dy: &mut [f64],
    ) {
        debug_assert_eq!(self.dims(), (N1, N2, M));
        let x1 = &y[..N1];
        let x2 = &y[N1..N1 + N2];
        let mut y2 = [0.0; M];
        match y2_hat {
            Some(held) => y2.copy_from_slice(&held[..M]),
            None => self.controller.output(x2, &mut y2),
        }
        let mut u1 = [0.0; M];
        for (u, v) in u1.iter_mut().zip(y2.iter()) {
            *u = -v;
        }
        let (dx, dq) = dy[..N1 + N2 + QUADRATURE_STATES].split_at_mut(N1 + N2);
        let (dx1, dx2) = dx.split_at_mut(N1);
        let h1 = self.plant.dynamics_and_energy(x1, &u1, dx1);
        self.controller.dynamics(x2, &y_hat[..M], dx2);
        let h2 = if self.metric.needs_h2() {
            self.controller.hamiltonian(x2)
        } else {
            0.0
        };
        let s = self.metric.value(x1, h1, h2);
        quadrature_rates(t, s, dq);
    }

    /// ξ̇ and the quadrature rates at (t, y) with u2 = ŷ1 held, and u1 = −y2 (direct)
    /// or u1 = −ŷ2 held (`y2_hat`, networked actuation).
    #[inline(always)]
    pub fn eval(
        &mut self,
        t: f64,
        y: &[f64],
        y_hat: &[f64],
        y2_hat: Option<&[f64]>,
        dy: &mut [f64],
    ) {
        let (n1, n2) = (self.n1, self.n2);
        let x1 = &y[..n1];
        let x2 = &y[n1..n1 + n2];
        match y2_hat {
            Some(held) => self.y2.copy_from_slice(held),
            None => self.controller.output(x2, self.y2),
        }
        for (u, v) in self.u1.iter_mut().zip(self.y2.iter()) {
            *u = -v;
        }
        let (dx, dq) = dy.split_at_mut(n1 + n2);
        let (dx1, dx2) = dx.split_at_mut(n1);
        let h1 = self.plant.dynamics_and_energy(x1, self.u1, dx1);
        self.controller.dynamics(x2, y_hat, dx2);
        let h2 = if self.metric.needs_h2() {
            self.controller.hamiltonian(x2)
        } else {
            0.0
        };
        let s = self.metric.value(x1, h1, h2);
        quadrature_rates(t, s, dq);
    }
}

/// One evaluation, as a visit (what [`ClosedLoop::rhs`] does).
struct Evaluate<'a> {
    t: f64,
    y: &'a [f64],
    y_hat: &'a [f64],
    y2_hat: Option<&'a [f64]>,
    dy: &'a mut [f64],
}

impl LoopVisitor for Evaluate<'_> {
    type Output = ();
    fn visit<P: PortHamiltonian, C: PortHamiltonian>(self, mut rhs: LoopRhs<'_, P, C>) {
        rhs.eval(self.t, self.y, self.y_hat, self.y2_hat, self.dy);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Evaluates the loop's right-hand side both ways; the two derivative vectors' bits.
    struct BothWays {
        t: f64,
        y: Vec<f64>,
        y_hat: Vec<f64>,
        y2_hat: Option<Vec<f64>>,
    }

    impl LoopVisitor for BothWays {
        type Output = (Vec<u64>, Vec<u64>);
        fn visit<P: PortHamiltonian, C: PortHamiltonian>(
            self,
            mut rhs: LoopRhs<'_, P, C>,
        ) -> Self::Output {
            let (mut general, mut fixed) = (vec![0.0; 6], vec![0.0; 6]);
            let held = self.y2_hat.as_deref();
            rhs.eval(self.t, &self.y, &self.y_hat, held, &mut general);
            rhs.eval_fixed::<2, 1, 1>(self.t, &self.y, &self.y_hat, held, &mut fixed);
            let bits = |v: Vec<f64>| v.into_iter().map(f64::to_bits).collect();
            (bits(general), bits(fixed))
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, rng_seed: proptest::test_runner::RngSeed::Fixed(12), ..ProptestConfig::default() })]

        #[test]
        fn grid_steps_with_dimensions_known_at_compile_time_give_the_general_ones_bits(
            q in -7.0..7.0f64, p in -5.0..5.0f64, x2 in -3.0..3.0f64, t in 0.0..20.0f64,
            u in -2.0..2.0f64, h2 in 0.0..3.0f64, metric in 0usize..3,
        ) {
            let metric_name = ["H1", "H", "q"][metric];
            let s = crate::Scenario::from_toml_str(
                crate::PAPER_SCENARIO,
                &[format!("experiment.metric=\"{metric_name}\"")],
            )
            .unwrap();
            let (plant, controller) = (s.build_plant().unwrap(), s.build_controller().unwrap());
            let metric = s.metric().unwrap();
            let (Model::Pendulum(pendulum), Model::Linear(spring)) = (&plant, &controller) else {
                panic!("the paper's loop");
            };
            let start = vec![q, p, 0.5, 0.25, 0.125];
            let (mut a, mut b) = (start.clone(), start);
            let (mut wa, mut wb) = (OdeWork::new(5), OdeWork::new(5));
            plant_step_fixed::<_, 2, 1>(pendulum, metric, &mut a, &mut wa, t, &[u], h2, 1e-3);
            plant_step_any(pendulum, metric, &mut b, &mut wb, t, &[u], h2, 1e-3);
            prop_assert_eq!(a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), b.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
            let (mut ca, mut cb) = ([x2], [x2]);
            let (mut wa, mut wb) = (OdeWork::new(1), OdeWork::new(1));
            controller_step_fixed::<_, 1, 1>(spring, &mut ca, &mut wa, t, &[u], 1e-3);
            controller_step_any(spring, &mut cb, &mut wb, t, &[u], 1e-3);
            prop_assert_eq!(ca[0].to_bits(), cb[0].to_bits());
        }

        #[test]
        fn the_evaluation_with_dimensions_known_at_compile_time_gives_the_general_ones_bits(
            q in -7.0..7.0f64, p in -5.0..5.0f64, x2 in -3.0..3.0f64, t in 0.0..20.0f64,
            y_hat in -2.0..2.0f64, held in proptest::option::of(-2.0..2.0f64),
            metric in 0usize..3,
        ) {
            let metric = ["H1", "H", "q"][metric];
            let s = crate::Scenario::from_toml_str(
                crate::PAPER_SCENARIO,
                &[format!("experiment.metric=\"{metric}\"")],
            )
            .unwrap();
            let mut cl = ClosedLoop::from_models(
                &s,
                s.build_plant().unwrap(),
                s.build_controller().unwrap(),
            )
            .unwrap();
            let (general, fixed) = cl.visit(BothWays {
                t,
                y: vec![q, p, x2, 0.5, 0.25, 0.125],
                y_hat: vec![y_hat],
                y2_hat: held.map(|h| vec![h]),
            });
            prop_assert_eq!(general, fixed);
        }
    }
}
