//! The networked interconnection of Σ1 and Σ2 in the form of the paper's eq. (xi):
//! ξ̇ = A∇H(ξ(t)) + A_d∇H(ξ(t−δ)) + A_e e(t−δ), with u1 = −y2 and u2 = ŷ1.
//! This is what `certify` consumes; nothing here knows about pendulums.

use crate::ph::{PortHamiltonian, StructureError};
use nalgebra::DMatrix;

/// Why the interconnection matrices cannot be formed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InterconnectionError {
    /// Σ1 or Σ2 has state-dependent structure matrices, so eq. (xi) has no constant A.
    #[error("the {which} ({name}) has state-dependent J, R or G; Assumption 3 of the paper (constant J_i, R_i, G_i) is required")]
    NotConstant {
        /// Which side: "plant" or "controller".
        which: &'static str,
        /// The model's short name ("pendulum", "linear").
        name: &'static str,
    },
    /// dim y1 ≠ dim u2, so the two systems cannot be connected port to port.
    #[error("port dimensions differ: plant y1 has {plant}, controller u2 has {controller}")]
    PortMismatch {
        /// Port dimension m of the plant Σ1.
        plant: usize,
        /// Port dimension of the controller Σ2.
        controller: usize,
    },
    /// One of the systems is not a valid pH system.
    #[error(transparent)]
    Structure(#[from] StructureError),
}

/// A, A_d, A_e, 𝒢 of eq. (xi) plus the Hessian polytope of the total Hamiltonian.
#[derive(Debug, Clone, PartialEq)]
pub struct Interconnection {
    /// A: the undelayed part, block [[J1 − R1, −G1G2ᵀ], [0, J2 − R2]].
    pub a: DMatrix<f64>,
    /// A_d: the part acting on ∇H(ξ(t−δ)), block [[0, 0], [G2G1ᵀ, 0]] (u2 = ŷ1).
    pub a_d: DMatrix<f64>,
    /// A_e: how the trigger error e(t−δ) enters Σ2, block [0; G2].
    pub a_e: DMatrix<f64>,
    /// 𝒢 = [G1ᵀ 0]: y1 = 𝒢∇H.
    pub g_cal: DMatrix<f64>,
    /// ∇²H at the equilibrium ξ = 0 (local condition).
    pub hessian_at_equilibrium: DMatrix<f64>,
    /// Vertices of the Hessian polytope (global condition, Theorem 2).
    pub hessian_vertices: Vec<DMatrix<f64>>,
    /// State dimension of the plant Σ1.
    pub n1: usize,
    /// State dimension of the controller Σ2.
    pub n2: usize,
    /// Port dimension (of y1, u2 and e).
    pub m: usize,
    /// H = H1 + H2 radially unbounded with a unique minimum (both are); otherwise the
    /// set {∇H = 0} in the models' state names.
    pub energy: crate::ph::EnergyShape,
}

impl Interconnection {
    /// Forms eq. (xi) for plant Σ1 and controller Σ2; both need constant J, R, G
    /// (Assumption 3) and matching port dimensions.
    pub fn new(
        plant: &dyn PortHamiltonian,
        controller: &dyn PortHamiltonian,
    ) -> Result<Self, InterconnectionError> {
        let s1 = plant
            .constant_structure()
            .ok_or(InterconnectionError::NotConstant {
                which: "plant",
                name: plant.name(),
            })?;
        let s2 = controller
            .constant_structure()
            .ok_or(InterconnectionError::NotConstant {
                which: "controller",
                name: controller.name(),
            })?;
        let (n1, n2, m) = (plant.state_dim(), controller.state_dim(), plant.port_dim());
        if controller.port_dim() != m {
            return Err(InterconnectionError::PortMismatch {
                plant: m,
                controller: controller.port_dim(),
            });
        }
        let n = n1 + n2;
        let b1 = &s1.j - &s1.r;
        let b2 = &s2.j - &s2.r;
        let mut a = DMatrix::zeros(n, n);
        a.view_mut((0, 0), (n1, n1)).copy_from(&b1);
        a.view_mut((0, n1), (n1, n2))
            .copy_from(&(-(&s1.g * s2.g.transpose())));
        a.view_mut((n1, n1), (n2, n2)).copy_from(&b2);
        let mut a_d = DMatrix::zeros(n, n);
        a_d.view_mut((n1, 0), (n2, n1))
            .copy_from(&(&s2.g * s1.g.transpose()));
        let mut a_e = DMatrix::zeros(n, m);
        a_e.view_mut((n1, 0), (n2, m)).copy_from(&s2.g);
        let mut g_cal = DMatrix::zeros(m, n);
        g_cal.view_mut((0, 0), (m, n1)).copy_from(&s1.g.transpose());

        let zero1 = vec![0.0; n1];
        let zero2 = vec![0.0; n2];
        let hessian_at_equilibrium =
            block_diag(&plant.hessian(&zero1), &controller.hessian(&zero2));
        let b1 = plant.hessian_bounds();
        let b2 = controller.hessian_bounds();
        let lower = block_diag(&b1.lower, &b2.lower);
        let upper = block_diag(&b1.upper, &b2.upper);
        use crate::ph::EnergyShape;
        let part = |shape: EnergyShape, side: &str| match shape {
            EnergyShape::Proper => format!("{side} state 0"),
            EnergyShape::CriticalSet(set) => set,
        };
        let energy = match (plant.energy_shape(), controller.energy_shape()) {
            (EnergyShape::Proper, EnergyShape::Proper) => EnergyShape::Proper,
            (e1, e2) => EnergyShape::CriticalSet(format!(
                "{}; {}",
                part(e1, "plant"),
                part(e2, "controller")
            )),
        };
        Ok(Self {
            a,
            a_d,
            a_e,
            g_cal,
            hessian_at_equilibrium,
            hessian_vertices: box_vertices(&lower, &upper),
            n1,
            n2,
            m,
            energy,
        })
    }

    /// Dimension of ξ.
    pub fn n(&self) -> usize {
        self.n1 + self.n2
    }
}

/// The vertices of the Hessian polytope of H = H1 + H2 when the plant's state stays in
/// `plant_box` (a regional certificate; the controller's Hessian bounds are its global ones).
pub fn region_vertices(
    plant: &dyn PortHamiltonian,
    controller: &dyn PortHamiltonian,
    plant_box: &crate::ph::StateBox,
) -> Vec<DMatrix<f64>> {
    let b1 = plant.hessian_bounds_in(plant_box);
    let b2 = controller.hessian_bounds();
    box_vertices(
        &block_diag(&b1.lower, &b2.lower),
        &block_diag(&b1.upper, &b2.upper),
    )
}

fn block_diag(a: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
    let (n1, n2) = (a.nrows(), b.nrows());
    let mut out = DMatrix::zeros(n1 + n2, n1 + n2);
    out.view_mut((0, 0), (n1, n1)).copy_from(a);
    out.view_mut((n1, n1), (n2, n2)).copy_from(b);
    out
}

/// All vertices of the box {lower ≤ H ≤ upper} of symmetric matrices: every free entry
/// (lower < upper, counted once per symmetric pair) at either end.
fn box_vertices(lower: &DMatrix<f64>, upper: &DMatrix<f64>) -> Vec<DMatrix<f64>> {
    let n = lower.nrows();
    let free: Vec<(usize, usize)> = (0..n)
        .flat_map(|j| (0..=j).map(move |i| (i, j)))
        .filter(|&(i, j)| lower[(i, j)] < upper[(i, j)])
        .collect();
    (0..1usize << free.len())
        .map(|mask| {
            let mut h = lower.clone();
            for (bit, &(i, j)) in free.iter().enumerate() {
                let v = if mask >> bit & 1 == 1 {
                    upper[(i, j)]
                } else {
                    lower[(i, j)]
                };
                h[(i, j)] = v;
                h[(j, i)] = v;
            }
            h
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ph::{LinearPh, Pendulum};
    use nalgebra::dmatrix;

    #[test]
    fn pendulum_loop_has_the_papers_matrices() {
        let ic = Interconnection::new(
            &Pendulum::new(0.1).unwrap(),
            &LinearPh::spring_damper(3.0, 1.0).unwrap(),
        )
        .unwrap();
        assert_eq!(
            ic.a,
            dmatrix![0.0, 1.0, 0.0; -1.0, -0.1, -1.0; 0.0, 0.0, -1.0]
        );
        assert_eq!(
            ic.a_d,
            dmatrix![0.0, 0.0, 0.0; 0.0, 0.0, 0.0; 0.0, 1.0, 0.0]
        );
        assert_eq!(ic.a_e, dmatrix![0.0; 0.0; 1.0]);
        assert_eq!(ic.g_cal, dmatrix![0.0, 1.0, 0.0]);
        assert_eq!(
            ic.hessian_at_equilibrium,
            DMatrix::from_diagonal(&nalgebra::dvector![1.0, 1.0, 3.0])
        );
        assert_eq!(ic.hessian_vertices.len(), 2);
        assert!(ic
            .hessian_vertices
            .contains(&DMatrix::from_diagonal(&nalgebra::dvector![-1.0, 1.0, 3.0])));
        assert!(ic
            .hessian_vertices
            .contains(&DMatrix::from_diagonal(&nalgebra::dvector![1.0, 1.0, 3.0])));
    }

    #[test]
    fn a_constant_hessian_has_one_vertex() {
        let one = |v: f64| DMatrix::from_element(1, 1, v);
        let plant = LinearPh::new(one(0.0), one(0.5), one(1.0), one(2.0)).unwrap();
        let ic = Interconnection::new(&plant, &LinearPh::spring_damper(3.0, 1.0).unwrap()).unwrap();
        assert_eq!(ic.hessian_vertices, vec![ic.hessian_at_equilibrium.clone()]);
    }

    #[test]
    fn mismatched_ports_are_rejected() {
        let plant = LinearPh::new(
            DMatrix::zeros(2, 2),
            DMatrix::identity(2, 2),
            DMatrix::identity(2, 2),
            DMatrix::identity(2, 2),
        )
        .unwrap();
        let e = Interconnection::new(&plant, &LinearPh::spring_damper(3.0, 1.0).unwrap());
        assert!(matches!(
            e,
            Err(InterconnectionError::PortMismatch {
                plant: 2,
                controller: 1
            })
        ));
    }
}
