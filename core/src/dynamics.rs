//! Lagrangian dynamics with the angles as generalised coordinates
//! (seed 001 eqs. (9)-(15)):
//!
//! `M(theta) theta_dd + V(theta, theta_dot) + G(theta) = tau_theta - tau_e`,
//! `V = C(theta, theta_dot) theta_dot`, `tau_theta = J_theta^T F`.
//!
//! # Model (docs/design.md §2)
//!
//! * Platform: mass `m_p`, centre of mass at `C1 = R (0, 0, lp)`, principal
//!   inertia about `C1` along the platform axes. It is represented *exactly*
//!   by six point masses `m_p / 6` at `C1 +- d_k e_k` (platform frame), with
//!   `d_k^2 = 3 J_kk / m_p` and `J_kk = (I_ii + I_jj - I_kk) / 2` the second
//!   moments: a rigid body's kinetic and potential energy depend only on its
//!   mass, centre of mass and inertia tensor, so the six points are the same
//!   body. (This needs the triangle inequality `I_kk <= I_ii + I_jj`, which
//!   every physical body satisfies.)
//! * Each leg: a cylinder pivoting at `a_i` with its centre of mass at
//!   `a_i + e_c s_i` and a piston rod fixed to `P_i` with its centre of mass
//!   at `P_i - e_r s_i`, both slender: point masses with no inertia about
//!   their own centre of mass (the spin of a slender leg about its axis is not
//!   determined by the platform motion and carries no inertia).
//!
//! So the whole model is 14 point masses `m_k` at positions `p_k(theta)`.
//! With `A_k = dp_k/dtheta` (3x3) and the polarised second derivative
//! `Q_k(a, b) = sum_jl d2p_k/dtheta_j dtheta_l a_j b_l`:
//!
//! * `M = sum_k m_k A_k^T A_k`,
//! * Christoffel symbols of the first kind: for point masses
//!   `Gamma_ijl = 1/2 (dM_ij/dl + dM_il/dj - dM_jl/di) = sum_k m_k
//!   (dp_k/di) . (d2p_k/dj dl)`, so column `j` of `C` is
//!   `sum_k m_k A_k^T Q_k(e_j, theta_dot)` and `V = C theta_dot =
//!   sum_k m_k A_k^T Q_k(theta_dot, theta_dot)`,
//! * `G = dU/dtheta = g sum_k m_k A_k^T e_z`.
//!
//! `M_dot - 2 C` is skew-symmetric for this `C` (seed 001 eq. (35)); the
//! integration tests check it, and `M` against the Hessian of a kinetic
//! energy computed from rigid-body velocities.

use crate::geometry::Geometry;
use crate::kinematics::{self, Pose};
use crate::real::Real;
use nalgebra::{Matrix3, Matrix4x3, Vector3};

mod payload;
pub use payload::PayloadParams;
use payload::PayloadTerms;

/// Points of the rigid bodies: 6 for the platform, 6 for the payload.
const BODY: usize = 12;

/// Number of point masses of the model (12 body points + 2 per leg).
const POINTS: usize = BODY + 8;

/// Why a set of dynamics parameters was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DynamicsError {
    /// A parameter is NaN or infinite. Carries the parameter's name.
    NotFinite(&'static str),
    /// A parameter that must be positive (platform mass, inertia) is not.
    NotPositive(&'static str),
    /// A parameter that must not be negative (leg masses, offsets) is.
    Negative(&'static str),
    /// The platform inertia violates the triangle inequality
    /// `I_kk <= I_ii + I_jj`: no physical body has it.
    InertiaNotPhysical,
}

impl core::fmt::Display for DynamicsError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            DynamicsError::NotFinite(n) => write!(f, "dynamics parameter `{n}` is not finite"),
            DynamicsError::NotPositive(n) => {
                write!(f, "dynamics parameter `{n}` must be positive")
            }
            DynamicsError::Negative(n) => {
                write!(f, "dynamics parameter `{n}` must not be negative")
            }
            DynamicsError::InertiaNotPhysical => {
                f.write_str("platform inertia violates the triangle inequality I_kk <= I_ii + I_jj")
            }
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for DynamicsError {}

/// Raw inertial parameters in `f64` (SI units), as read from a parameter
/// file. Defaults are docs/design.md §2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DynamicsParams {
    /// Platform mass (kg), centre of mass at `C1`. Must be positive.
    pub platform_mass: f64,
    /// Platform principal inertia about `C1` along the platform axes
    /// `(Ixx, Iyy, Izz)` (kg m^2).
    pub platform_inertia: [f64; 3],
    /// Mass of each cylinder (kg), may be zero.
    pub cylinder_mass: f64,
    /// Distance of the cylinder's centre of mass from `a_i` along the leg (m).
    pub cylinder_com: f64,
    /// Mass of each piston rod (kg), may be zero.
    pub rod_mass: f64,
    /// Distance of the rod's centre of mass from `P_i` along the leg (m).
    pub rod_com: f64,
    /// Gravitational acceleration along `-z0` (m/s^2); zero switches gravity
    /// off.
    pub gravity: f64,
    /// A payload fixed to the platform; [`PayloadParams::NONE`] by default.
    pub payload: PayloadParams,
}

impl Default for DynamicsParams {
    fn default() -> Self {
        DynamicsParams {
            platform_mass: 1.0,
            platform_inertia: [1.0e-3, 1.0e-3, 1.5e-3],
            cylinder_mass: 0.30,
            cylinder_com: 0.06,
            rod_mass: 0.10,
            rod_com: 0.05,
            gravity: 9.81,
            payload: PayloadParams::NONE,
        }
    }
}

impl DynamicsParams {
    /// The same machine with every mass and inertia multiplied by
    /// `1 + factor` (centres of mass and gravity unchanged): the nominal
    /// model of a controller with a relative inertial error `factor`.
    pub fn scaled(&self, factor: f64) -> Self {
        let k = 1.0 + factor;
        DynamicsParams {
            platform_mass: self.platform_mass * k,
            platform_inertia: [
                self.platform_inertia[0] * k,
                self.platform_inertia[1] * k,
                self.platform_inertia[2] * k,
            ],
            cylinder_mass: self.cylinder_mass * k,
            rod_mass: self.rod_mass * k,
            payload: self.payload.scaled(k),
            ..*self
        }
    }

    /// The same machine without leg masses (platform only).
    pub fn platform_only(&self) -> Self {
        DynamicsParams {
            cylinder_mass: 0.0,
            rod_mass: 0.0,
            ..*self
        }
    }
}

/// Angles, rates and (optionally used) accelerations of the platform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointState<T: Real> {
    /// Angles `(tx, ty, tz)` (rad).
    pub theta: Vector3<T>,
    /// Angle rates (rad/s).
    pub theta_dot: Vector3<T>,
}

impl<T: Real> JointState<T> {
    /// At rest at `theta`.
    pub fn at_rest(theta: Vector3<T>) -> Self {
        JointState {
            theta,
            theta_dot: Vector3::zeros(),
        }
    }
    /// The angles as a [`Pose`].
    pub fn pose(&self) -> Pose<T> {
        Pose::from_vector(&self.theta)
    }
    /// `true` when every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.theta
            .iter()
            .chain(self.theta_dot.iter())
            .all(|x| x.finite())
    }
}

/// `M`, `V` and `G` at one state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DynamicTerms<T: Real> {
    /// Inertia matrix `M(theta)` (kg m^2), symmetric positive definite.
    pub m: Matrix3<T>,
    /// Coriolis and centrifugal torques `V = C theta_dot` (N m).
    pub v: Vector3<T>,
    /// Gravity torques `G = dU/dtheta` (N m).
    pub g: Vector3<T>,
    /// `J_theta` at the same angles (`l_dot = J_theta theta_dot`).
    pub j_theta: Matrix4x3<T>,
}

/// The dynamic model of the shoulder: geometry plus inertial parameters,
/// validated. See the module documentation for the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dynamics<T: Real> {
    geometry: Geometry<T>,
    params: DynamicsParams,
    /// Platform point offsets from C (platform frame).
    platform_points: [Vector3<T>; BODY],
    platform_point_mass: T,
    platform_mass: T,
    /// Principal platform inertia about C in the platform frame.
    platform_inertia_c_diag: Vector3<T>,
    payload_point_mass: T,
    payload: Option<PayloadTerms<T>>,
    cylinder_mass: T,
    cylinder_com: T,
    rod_mass: T,
    rod_com: T,
    gravity: T,
}

/// Position-dependent quantities shared by all evaluations at one `theta`.
struct Configuration<T: Real> {
    /// Columns of `E(theta)`: the rotation axes of the three angles.
    u: [Vector3<T>; 3],
    /// Platform points (base frame), relative to C.
    plat: [Vector3<T>; BODY],
    /// End points P1, P2 (base frame).
    ends: [Vector3<T>; 2],
    /// Leg unit vectors `s_i` and lengths `l_i`.
    s: [Vector3<T>; 4],
    l: [T; 4],
}

/// First-order motion of one platform end point and its leg along one
/// direction `a` of `theta_dot`.
#[derive(Clone, Copy)]
struct LegRate<T: Real> {
    d_dot: Vector3<T>,
    l_dot: T,
    s_dot: Vector3<T>,
}

impl<T: Real> Dynamics<T> {
    /// Validates the parameters against the geometry and builds the model.
    pub fn new(geometry: Geometry<T>, p: &DynamicsParams) -> Result<Self, DynamicsError> {
        let named = [
            ("platform_mass", p.platform_mass),
            ("platform_inertia", p.platform_inertia[0]),
            ("platform_inertia", p.platform_inertia[1]),
            ("platform_inertia", p.platform_inertia[2]),
            ("cylinder_mass", p.cylinder_mass),
            ("cylinder_com", p.cylinder_com),
            ("rod_mass", p.rod_mass),
            ("rod_com", p.rod_com),
            ("gravity", p.gravity),
        ];
        for (name, v) in named {
            if !v.is_finite() {
                return Err(DynamicsError::NotFinite(name));
            }
        }
        if p.platform_mass <= 0.0 {
            return Err(DynamicsError::NotPositive("platform_mass"));
        }
        if p.platform_inertia.iter().any(|&i| i <= 0.0) {
            return Err(DynamicsError::NotPositive("platform_inertia"));
        }
        for (name, v) in [
            ("cylinder_mass", p.cylinder_mass),
            ("cylinder_com", p.cylinder_com),
            ("rod_mass", p.rod_mass),
            ("rod_com", p.rod_com),
            ("gravity", p.gravity),
        ] {
            if v < 0.0 {
                return Err(DynamicsError::Negative(name));
            }
        }
        let [ixx, iyy, izz] = p.platform_inertia;
        if payload::second_moments(&p.platform_inertia)
            .iter()
            .any(|&j| j < 0.0)
        {
            return Err(DynamicsError::InertiaNotPhysical);
        }
        p.payload.validate()?;
        let gp = geometry.params();
        let c1 = Vector3::new(T::zero(), T::zero(), T::c(gp.lp));
        let plat = payload::six_points(c1, p.platform_mass, &p.platform_inertia);
        let l = &p.payload;
        let centre = Vector3::new(T::c(l.com[0]), T::c(l.com[1]), T::c(gp.lp + l.com[2]));
        let load = payload::six_points(centre, l.mass, &l.inertia);
        let mut platform_points = [c1; BODY];
        platform_points[..6].copy_from_slice(&plat);
        platform_points[6..].copy_from_slice(&load);
        Ok(Dynamics {
            geometry,
            params: *p,
            platform_points,
            platform_point_mass: T::c(p.platform_mass / 6.0),
            payload_point_mass: T::c(l.mass / 6.0),
            payload: PayloadTerms::new(l, gp.lp, p.gravity),
            platform_mass: T::c(p.platform_mass),
            platform_inertia_c_diag: Vector3::new(
                T::c(ixx + p.platform_mass * gp.lp * gp.lp),
                T::c(iyy + p.platform_mass * gp.lp * gp.lp),
                T::c(izz),
            ),
            cylinder_mass: T::c(p.cylinder_mass),
            cylinder_com: T::c(p.cylinder_com),
            rod_mass: T::c(p.rod_mass),
            rod_com: T::c(p.rod_com),
            gravity: T::c(p.gravity),
        })
    }

    /// The geometry of this model.
    pub fn geometry(&self) -> &Geometry<T> {
        &self.geometry
    }

    /// The parameters this model was built from.
    pub fn params(&self) -> &DynamicsParams {
        &self.params
    }

    /// The point masses in the model's order (6 platform points, then per
    /// leg 1..4 the cylinder and the rod).
    fn masses(&self) -> [T; POINTS] {
        let mut m = [self.platform_point_mass; POINTS];
        for k in 6..BODY {
            m[k] = self.payload_point_mass;
        }
        for i in 0..4 {
            m[BODY + 2 * i] = self.cylinder_mass;
            m[BODY + 1 + 2 * i] = self.rod_mass;
        }
        m
    }

    fn configuration(&self, theta: &Vector3<T>) -> Configuration<T> {
        let pose = Pose::from_vector(theta);
        let r = kinematics::rotation(&pose);
        let e = kinematics::euler_rate_matrix(&pose);
        let u = [
            e.column(0).into_owned(),
            e.column(1).into_owned(),
            e.column(2).into_owned(),
        ];
        let mut plat = [Vector3::zeros(); BODY];
        for (dst, src) in plat.iter_mut().zip(self.platform_points.iter()) {
            *dst = r * src;
        }
        let pts = kinematics::platform_points(&self.geometry, &r);
        let ends = [pts[0], pts[2]];
        let a = self.geometry.base_points();
        let mut s = [Vector3::zeros(); 4];
        let mut l = [T::one(); 4];
        for i in 0..4 {
            let d = pts[i] - a[i];
            let n = T::core_norm(&d);
            // P_i lies at height lp - lk > 0 above the base plane for every
            // orientation with |ty|, |tx| < pi/2, so n > 0; stay safe anyway.
            let n = n.max(T::eps());
            l[i] = n;
            s[i] = d / n;
        }
        Configuration {
            u,
            plat,
            ends,
            s,
            l,
        }
    }

    /// Angular velocity `omega = E a` of a direction `a` of `theta_dot`.
    fn omega(c: &Configuration<T>, a: &Vector3<T>) -> Vector3<T> {
        c.u[0] * a.x + c.u[1] * a.y + c.u[2] * a.z
    }

    /// Polarised bias angular acceleration `W(a, b)`: the part of
    /// `omega_dot` that does not depend on `theta_dd`, as a symmetric
    /// bilinear form (`dE/dt theta_dot` for `a = b = theta_dot`).
    /// Uses `du_x/dty = u_y x u_x`, `du_x/dtz = u_z x u_x`,
    /// `du_y/dtz = u_z x u_y`, all other derivatives zero.
    fn omega_bias(u: &[Vector3<T>; 3], a: &Vector3<T>, b: &Vector3<T>) -> Vector3<T> {
        let half = T::c(0.5);
        let xy = (a.x * b.y + b.x * a.y) * half;
        let xz = (a.x * b.z + b.x * a.z) * half;
        let yz = (a.y * b.z + b.y * a.z) * half;
        u[1].cross(&u[0]) * xy + u[2].cross(&u[0]) * xz + u[2].cross(&u[1]) * yz
    }

    /// Velocity of a point fixed to the platform at `p` (base frame, from C)
    /// for the angular velocity `w`.
    #[inline]
    fn body_velocity(w: &Vector3<T>, p: &Vector3<T>) -> Vector3<T> {
        w.cross(p)
    }

    /// Polarised acceleration of a body-fixed point: `W x p + 1/2 (wa x (wb
    /// x p) + wb x (wa x p))`.
    #[inline]
    fn body_acceleration(
        wab: &Vector3<T>,
        wa: &Vector3<T>,
        wb: &Vector3<T>,
        p: &Vector3<T>,
    ) -> Vector3<T> {
        let half = T::c(0.5);
        wab.cross(p) + (wa.cross(&wb.cross(p)) + wb.cross(&wa.cross(p))) * half
    }

    fn leg_rate(c: &Configuration<T>, leg: usize, w: &Vector3<T>) -> LegRate<T> {
        let p = c.ends[leg / 2];
        let d_dot = Self::body_velocity(w, &p);
        let s = c.s[leg];
        let l_dot = s.dot(&d_dot);
        let s_dot = (d_dot - s * l_dot) / c.l[leg];
        LegRate {
            d_dot,
            l_dot,
            s_dot,
        }
    }

    /// Velocities of all 14 points along the direction `a` of `theta_dot`.
    fn velocities(&self, c: &Configuration<T>, a: &Vector3<T>) -> [Vector3<T>; POINTS] {
        let w = Self::omega(c, a);
        let mut v = [Vector3::zeros(); POINTS];
        for k in 0..BODY {
            v[k] = Self::body_velocity(&w, &c.plat[k]);
        }
        for i in 0..4 {
            let r = Self::leg_rate(c, i, &w);
            v[BODY + 2 * i] = r.s_dot * self.cylinder_com;
            v[BODY + 1 + 2 * i] = r.d_dot - r.s_dot * self.rod_com;
        }
        v
    }

    /// Polarised accelerations `Q_k(a, b)` of all 14 points (the
    /// `theta_dd`-free part, symmetric bilinear in `a`, `b`).
    fn accelerations(
        &self,
        c: &Configuration<T>,
        a: &Vector3<T>,
        b: &Vector3<T>,
    ) -> [Vector3<T>; POINTS] {
        let wa = Self::omega(c, a);
        let wb = Self::omega(c, b);
        let wab = Self::omega_bias(&c.u, a, b);
        let mut q = [Vector3::zeros(); POINTS];
        for k in 0..BODY {
            q[k] = Self::body_acceleration(&wab, &wa, &wb, &c.plat[k]);
        }
        let ends_acc = [
            Self::body_acceleration(&wab, &wa, &wb, &c.ends[0]),
            Self::body_acceleration(&wab, &wa, &wb, &c.ends[1]),
        ];
        let a_pts = self.geometry.base_points();
        for i in 0..4 {
            let ra = Self::leg_rate(c, i, &wa);
            let rb = Self::leg_rate(c, i, &wb);
            let s = c.s[i];
            let l = c.l[i];
            let d = c.ends[i / 2] - a_pts[i];
            let d_dd = ends_acc[i / 2];
            // l l_dd = d_dot.d_dot + d.d_dd - l_dot^2  (from l^2 = d.d)
            let l_dd = (ra.d_dot.dot(&rb.d_dot) + d.dot(&d_dd) - ra.l_dot * rb.l_dot) / l;
            // d = l s  =>  d_dd = l_dd s + 2 l_dot s_dot + l s_dd
            let s_dd = (d_dd - s * l_dd - ra.s_dot * rb.l_dot - rb.s_dot * ra.l_dot) / l;
            q[BODY + 2 * i] = s_dd * self.cylinder_com;
            q[BODY + 1 + 2 * i] = d_dd - s_dd * self.rod_com;
        }
        q
    }

    /// Velocity Jacobians `A_k = dp_k/dtheta` of all points, and `J_theta`.
    fn jacobians(&self, c: &Configuration<T>) -> ([Matrix3<T>; POINTS], Matrix4x3<T>) {
        let mut jac = [Matrix3::zeros(); POINTS];
        let mut j_theta = Matrix4x3::zeros();
        for col in 0..3 {
            let mut e = Vector3::zeros();
            e[col] = T::one();
            let v = self.velocities(c, &e);
            for k in 0..POINTS {
                jac[k].set_column(col, &v[k]);
            }
            for i in 0..4 {
                j_theta[(i, col)] = Self::leg_rate(c, i, &c.u[col]).l_dot;
            }
        }
        (jac, j_theta)
    }

    /// `M`, `V` and `G` (and `J_theta`) at one state: everything the forward
    /// and the inverse dynamics need, in one pass.
    ///
    /// This is the fast path used by the plant and the controller, written
    /// per body rather than per point (and so an independent computation of
    /// the same model; the tests compare it with the point-mass
    /// [`Dynamics::coriolis_matrix`] and energies):
    ///
    /// * platform, a rigid body rotating about C, in its own frame: with
    ///   `omega_b = W theta_dot`, `W = R^T E`, and the principal inertia
    ///   about C `D = I_c1 + m lp^2 diag(1, 1, 0)`: `M_p = W^T D W`,
    ///   `V_p = W^T (D W_dot theta_dot + omega_b x D omega_b)` (Euler),
    ///   `G_p = m g lp d(R33)/dtheta`;
    /// * legs, in terms of the end-point velocity `d_dot = P_dot`: with
    ///   `Pi = I - s s^T`, the cylinder moves at `(e_c/l) Pi d_dot` and the
    ///   rod at `(I - (e_r/l) Pi) d_dot`, so the legs at one end point add
    ///   `A_P^T K A_P` to `M`, `K = sum m_r I + (m_c (e_c/l)^2 + m_r ((e_r/l)^2
    ///   - 2 e_r/l)) Pi`, and `A_P^T B^T m a_bias` to `V`
    ///   (`A_P = dP/dtheta`, `B` the body's velocity map above).
    pub fn terms(&self, state: &JointState<T>) -> DynamicTerms<T> {
        // The same formulas as the matrix form kept in the tests
        // (`terms_matrix_form`), written out entry by entry so that the
        // known zeros and ones of E, W and A_P cost nothing: the plant
        // evaluates this four times per 10 kHz step.
        let th = &state.theta;
        let (a, b, c) = (state.theta_dot.x, state.theta_dot.y, state.theta_dot.z);
        let (sx, cx) = th.x.sin_cos_fast();
        let (sy, cy) = th.y.sin_cos_fast();
        let (sz, cz) = th.z.sin_cos_fast();
        let zero = T::zero();
        // E's columns u0 = (cz cy, sz cy, -sy), u1 = (-sz, cz, 0), u2 = z;
        // omega = E theta_dot, wb = W(theta_dot, theta_dot) (`omega_bias`).
        let (czcy, szcy) = (cz * cy, sz * cy);
        let u0 = Vector3::new(czcy, szcy, -sy);
        let om = Vector3::new(czcy * a - sz * b, szcy * a + cz * b, c - sy * a);
        let (ab, ac, bc) = (a * b, a * c, b * c);
        let wb = Vector3::new(
            -(cz * sy) * ab - szcy * ac - cz * bc,
            -(sz * sy) * ab + czcy * ac - sz * bc,
            -cy * ab,
        );
        // Platform in the body frame: omega_b = W theta_dot, W = R^T E with
        // rows (1, 0, -sy), (0, cx, sx cy), (0, -sx, cx cy).
        let (sxcy, cxcy) = (sx * cy, cx * cy);
        let w_dot_td = Vector3::new(
            -cy * b * c,
            -sx * ab + (cxcy * a - sx * sy * b) * c,
            -cx * ab - (sxcy * a + cx * sy * b) * c,
        );
        let ob = Vector3::new(a - sy * c, cx * b + sxcy * c, cxcy * c - sx * b);
        let di = self.platform_inertia_c_diag;
        let q = di.component_mul(&w_dot_td) + ob.cross(&di.component_mul(&ob));
        let mut v = Vector3::new(q.x, cx * q.y - sx * q.z, sxcy * q.y + cxcy * q.z - sy * q.x);
        // M = W^T D W, upper triangle (m01 = 0 for the platform).
        let m00 = di.x;
        let m01 = zero;
        let m02 = -sy * di.x;
        let m11 = cx * cx * di.y + sx * sx * di.z;
        let m12 = cx * sxcy * di.y - sx * cxcy * di.z;
        let m22 = sy * sy * di.x + sxcy * sxcy * di.y + cxcy * cxcy * di.z;
        let mgl = self.platform_mass * self.gravity * self.geometry.lp();
        let mut g = Vector3::new(-sxcy * mgl, -sy * cx * mgl, zero);
        // Legs, per platform end point P = h R_z -+ ld R_y.
        let h = self.geometry.platform_height();
        let ld = self.geometry.ld();
        let sysx = sy * sx;
        let sycx = sy * cx;
        let ry = Vector3::new(cz * sysx - sz * cx, sz * sysx + cz * cx, sxcy);
        let rz = Vector3::new(cz * sycx + sz * sx, sz * sycx - cz * sx, cxcy);
        let ends = [rz * h - ry * ld, rz * h + ry * ld];
        let mut mu = [m00, m01, m02, m11, m12, m22];
        let j_theta = self.legs(&ends, &[u0, om, wb], (sz, cz), &mut mu, &mut v, &mut g);
        if let Some(load) = &self.payload {
            let w = Matrix3::new(T::one(), zero, -sy, zero, cx, sxcy, zero, -sx, cxcy);
            let trig = (sx, cx, sy, cy);
            load.add(&w, &ob, &w_dot_td, trig, (&mut mu, &mut v, &mut g));
        }
        let [m00, m01, m02, m11, m12, m22] = mu;
        let m = Matrix3::new(m00, m01, m02, m01, m11, m12, m02, m12, m22);
        DynamicTerms { m, v, g, j_theta }
    }

    /// The legs' part of [`Dynamics::terms`]: adds to `M` (upper triangle
    /// `mu`), `V` and `G`, returns `J_theta`. `ends` are the end points
    /// `P1, P2`, `w = [u0, omega, wb]` (see `terms`), `(sz, cz)` of `tz`.
    ///
    /// Computed in four lanes, one per leg (leg `i` on end point `i / 2`),
    /// so that every line is one or two SIMD operations. With `Pi = I - s
    /// s^T`, `q = Pi p_dd` and `sigma = Pi s_dd = (q - 2 l_dot s_dot) / l`,
    /// the bias force of a leg's cylinder and rod, `Pi x + m_r acc_r` with
    /// `x = m_c (e_c/l) e_c s_dd - m_r (e_r/l) acc_r`, `acc_r = p_dd - e_r
    /// s_dd`, is (using `s . s_dd = -|s_dot|^2`) `gamma sigma - m_r (e_r/l)
    /// q + m_r e_r |s_dot|^2 s + m_r p_dd`, `gamma = m_c e_c^2/l + m_r e_r
    /// (e_r/l - 1)`.
    #[inline(always)]
    fn legs(
        &self,
        ends: &[Vector3<T>; 2],
        w: &[Vector3<T>; 3],
        (sz, cz): (T, T),
        mu: &mut [T; 6],
        v: &mut Vector3<T>,
        g: &mut Vector3<T>,
    ) -> Matrix4x3<T> {
        let zero = T::zero();
        let one = T::one();
        let [u0, om, wb] = w;
        let base = self.geometry.base_points();
        // End point of each leg, A_P's columns a0 = u0 x P, a1 = u1 x P,
        // a2 = u2 x P = (-py, px, 0), P_dot = omega x P, P_dd = wb x P +
        // omega x P_dot.
        let px = [ends[0].x, ends[0].x, ends[1].x, ends[1].x];
        let py = [ends[0].y, ends[0].y, ends[1].y, ends[1].y];
        let pz = [ends[0].z, ends[0].z, ends[1].z, ends[1].z];
        let mut a0 = [[zero; 4]; 3];
        let mut a1 = [[zero; 4]; 3];
        let mut pd = [[zero; 4]; 3];
        let mut pdd = [[zero; 4]; 3];
        for i in 0..4 {
            a0[0][i] = u0.y * pz[i] - u0.z * py[i];
            a0[1][i] = u0.z * px[i] - u0.x * pz[i];
            a0[2][i] = u0.x * py[i] - u0.y * px[i];
            a1[0][i] = cz * pz[i];
            a1[1][i] = sz * pz[i];
            a1[2][i] = -(sz * py[i]) - cz * px[i];
            pd[0][i] = om.y * pz[i] - om.z * py[i];
            pd[1][i] = om.z * px[i] - om.x * pz[i];
            pd[2][i] = om.x * py[i] - om.y * px[i];
            pdd[0][i] = (wb.y * pz[i] - wb.z * py[i]) + (om.y * pd[2][i] - om.z * pd[1][i]);
            pdd[1][i] = (wb.z * px[i] - wb.x * pz[i]) + (om.z * pd[0][i] - om.x * pd[2][i]);
            pdd[2][i] = (wb.x * py[i] - wb.y * px[i]) + (om.x * pd[1][i] - om.y * pd[0][i]);
        }
        // Leg directions and J_theta rows js = A_P^T s.
        let mut sv = [[zero; 4]; 3];
        let mut inv_l = [zero; 4];
        let mut js = [[zero; 4]; 3];
        for i in 0..4 {
            let dx = px[i] - base[i].x;
            let dy = py[i] - base[i].y;
            let dz = pz[i] - base[i].z;
            let l = (dx * dx + dy * dy + dz * dz).core_sqrt().max(T::eps());
            inv_l[i] = one / l;
            sv[0][i] = dx * inv_l[i];
            sv[1][i] = dy * inv_l[i];
            sv[2][i] = dz * inv_l[i];
            js[0][i] = a0[0][i] * sv[0][i] + a0[1][i] * sv[1][i] + a0[2][i] * sv[2][i];
            js[1][i] = a1[0][i] * sv[0][i] + a1[1][i] * sv[1][i] + a1[2][i] * sv[2][i];
            js[2][i] = -py[i] * sv[0][i] + px[i] * sv[1][i];
        }
        let mut j_theta = Matrix4x3::zeros();
        for i in 0..4 {
            for k in 0..3 {
                j_theta[(i, k)] = js[k][i];
            }
        }
        if self.cylinder_mass == zero && self.rod_mass == zero {
            return j_theta;
        }
        let (mc, mr) = (self.cylinder_mass, self.rod_mass);
        let (ec, er) = (self.cylinder_com, self.rod_com);
        let grav = self.gravity;
        let mut total = [zero; 4];
        let mut rank1 = [[zero; 4]; 6];
        let mut f = [[zero; 4]; 3];
        let mut grad = [[zero; 4]; 3];
        for i in 0..4 {
            let (kc, kr) = (ec * inv_l[i], er * inv_l[i]);
            let beta = mc * kc * kc + mr * (kr * kr - (kr + kr));
            total[i] = mr + beta;
            let (bx, by) = (js[0][i] * beta, js[1][i] * beta);
            rank1[0][i] = bx * js[0][i];
            rank1[1][i] = bx * js[1][i];
            rank1[2][i] = bx * js[2][i];
            rank1[3][i] = by * js[1][i];
            rank1[4][i] = by * js[2][i];
            rank1[5][i] = js[2][i] * beta * js[2][i];
            let (sx, sy, s_z) = (sv[0][i], sv[1][i], sv[2][i]);
            let l_dot = sx * pd[0][i] + sy * pd[1][i] + s_z * pd[2][i];
            let sdx = (pd[0][i] - sx * l_dot) * inv_l[i];
            let sdy = (pd[1][i] - sy * l_dot) * inv_l[i];
            let sdz = (pd[2][i] - s_z * l_dot) * inv_l[i];
            let sp = sx * pdd[0][i] + sy * pdd[1][i] + s_z * pdd[2][i];
            let qx = pdd[0][i] - sx * sp;
            let qy = pdd[1][i] - sy * sp;
            let qz = pdd[2][i] - s_z * sp;
            let two_l_dot = l_dot + l_dot;
            let gamma = ec * mc * kc + mr * er * (kr - one);
            let mkr = mr * kr;
            let ms = mr * er * (sdx * sdx + sdy * sdy + sdz * sdz);
            let gi = gamma * inv_l[i];
            f[0][i] = (qx - sdx * two_l_dot) * gi - qx * mkr + sx * ms;
            f[1][i] = (qy - sdy * two_l_dot) * gi - qy * mkr + sy * ms;
            f[2][i] = (qz - sdz * two_l_dot) * gi - qz * mkr + s_z * ms;
            let cg = grav * (mc * ec - mr * er) * inv_l[i];
            grad[0][i] = -(sx * s_z) * cg;
            grad[1][i] = -(sy * s_z) * cg;
            grad[2][i] = (one - s_z * s_z) * cg;
        }
        // Per end point: the rods' m_r P_dd and m_r g e_z of both legs, then
        // A_P^T (.) and M += A_P^T A_P total - sum beta js js^T.
        for e in 0..2 {
            let (i, j) = (2 * e, 2 * e + 1);
            let two_mr = mr + mr;
            let fe = [
                pdd[0][i] * two_mr + f[0][i] + f[0][j],
                pdd[1][i] * two_mr + f[1][i] + f[1][j],
                pdd[2][i] * two_mr + f[2][i] + f[2][j],
            ];
            let ge = [
                grad[0][i] + grad[0][j],
                grad[1][i] + grad[1][j],
                grad[2][i] + grad[2][j] + two_mr * grav,
            ];
            let at = |x: &[T; 3]| {
                Vector3::new(
                    a0[0][i] * x[0] + a0[1][i] * x[1] + a0[2][i] * x[2],
                    a1[0][i] * x[0] + a1[1][i] * x[1] + a1[2][i] * x[2],
                    -py[i] * x[0] + px[i] * x[1],
                )
            };
            *v += at(&fe);
            *g += at(&ge);
            let tot = total[i] + total[j];
            let (b0, b1, b2) = (
                [a0[0][i], a0[1][i], a0[2][i]],
                [a1[0][i], a1[1][i], a1[2][i]],
                [-py[i], px[i]],
            );
            let gram = [
                b0[0] * b0[0] + b0[1] * b0[1] + b0[2] * b0[2],
                b0[0] * b1[0] + b0[1] * b1[1] + b0[2] * b1[2],
                b0[0] * b2[0] + b0[1] * b2[1],
                b1[0] * b1[0] + b1[1] * b1[1] + b1[2] * b1[2],
                b1[0] * b2[0] + b1[1] * b2[1],
                b2[0] * b2[0] + b2[1] * b2[1],
            ];
            for k in 0..6 {
                mu[k] += gram[k] * tot - (rank1[k][i] + rank1[k][j]);
            }
        }
        j_theta
    }

    /// The matrix form of [`Dynamics::terms`] as first written (nalgebra
    /// products with the full E, W and A_P): the reference the
    /// entry-by-entry form is tested against.
    #[cfg(test)]
    fn terms_matrix_form(&self, state: &JointState<T>) -> DynamicTerms<T> {
        let th = &state.theta;
        let td = state.theta_dot;
        let (sx, cx) = th.x.sin_cos();
        let (sy, cy) = th.y.sin_cos();
        let (sz, cz) = th.z.sin_cos();
        let zero = T::zero();
        let one = T::one();
        // R = Rz Ry Rx and E (omega = E theta_dot), as in `kinematics`.
        let r = Matrix3::new(
            cz * cy,
            cz * sy * sx - sz * cx,
            cz * sy * cx + sz * sx,
            sz * cy,
            sz * sy * sx + cz * cx,
            sz * sy * cx - cz * sx,
            -sy,
            cy * sx,
            cy * cx,
        );
        let u = [
            Vector3::new(cz * cy, sz * cy, -sy),
            Vector3::new(-sz, cz, zero),
            Vector3::new(zero, zero, one),
        ];
        let om = u[0] * td.x + u[1] * td.y + u[2] * td.z;
        let wb = Self::omega_bias(&u, &td, &td);
        // Platform in the body frame: omega_b = W theta_dot, W = R^T E.
        let w = Matrix3::new(one, zero, -sy, zero, cx, sx * cy, zero, -sx, cx * cy);
        let w_dot_td = Vector3::new(
            -cy * td.y * td.z,
            -sx * td.x * td.y + (cx * cy * td.x - sx * sy * td.y) * td.z,
            -cx * td.x * td.y - (sx * cy * td.x + cx * sy * td.y) * td.z,
        );
        let ob = w * td;
        let di = self.platform_inertia_c_diag;
        let d_ob = di.component_mul(&ob);
        let wt = w.transpose();
        let mut m = wt * Matrix3::from_diagonal(&di) * w;
        let mut v = wt * (di.component_mul(&w_dot_td) + ob.cross(&d_ob));
        let mgl = self.platform_mass * self.gravity * self.geometry.lp();
        let mut g = Vector3::new(-cy * sx * mgl, -sy * cx * mgl, zero);
        // Legs, per platform end point.
        let h = self.geometry.platform_height();
        let ld = self.geometry.ld();
        let ry = r.column(1).into_owned();
        let rz = r.column(2).into_owned();
        let ends = [rz * h - ry * ld, rz * h + ry * ld];
        let a = self.geometry.base_points();
        let (mc, mr) = (self.cylinder_mass, self.rod_mass);
        let (ec, er) = (self.cylinder_com, self.rod_com);
        let grav = self.gravity;
        let two = T::c(2.0);
        let legs_massless = mc == zero && mr == zero;
        let mut j_theta = Matrix4x3::zeros();
        for (end, p) in ends.iter().enumerate() {
            let a_p = Matrix3::from_columns(&[u[0].cross(p), u[1].cross(p), u[2].cross(p)]);
            let at = a_p.transpose();
            let p_dot = om.cross(p);
            let p_dd = wb.cross(p) + om.cross(&p_dot);
            // M contribution: A_P^T K A_P with K = alpha I + sum beta_i Pi_i
            // = (alpha + sum beta_i) A_P^T A_P - sum beta_i js_i js_i^T,
            // js_i = A_P^T s_i (the leg's row of J_theta).
            let mut total = zero;
            let mut rank1 = Matrix3::zeros();
            let mut f = Vector3::zeros();
            let mut grad = Vector3::zeros();
            for leg in [2 * end, 2 * end + 1] {
                let d = p - a[leg];
                let l = d.norm().max(T::eps());
                let inv_l = one / l;
                let s = d * inv_l;
                let js = at * s;
                for col in 0..3 {
                    j_theta[(leg, col)] = js[col];
                }
                if legs_massless {
                    continue;
                }
                let (kc, kr) = (ec * inv_l, er * inv_l);
                let beta = mc * kc * kc + mr * (kr * kr - two * kr);
                total += mr + beta;
                rank1 += js * js.transpose() * beta;
                let l_dot = s.dot(&p_dot);
                let s_dot = (p_dot - s * l_dot) * inv_l;
                let l_dd = (p_dot.dot(&p_dot) + d.dot(&p_dd) - l_dot * l_dot) * inv_l;
                let s_dd = (p_dd - s * l_dd - s_dot * (two * l_dot)) * inv_l;
                let acc_r = p_dd - s_dd * er;
                // Pi x = x - s (s . x)
                let x = s_dd * (ec * mc * kc) - acc_r * (mr * kr);
                f += x - s * s.dot(&x) + acc_r * mr;
                let cg = grav * (mc * ec - mr * er) * inv_l;
                grad += (Vector3::z() - s * s.z) * cg;
                grad.z += mr * grav;
            }
            if !legs_massless {
                m += at * a_p * total - rank1;
                v += at * f;
                g += at * grad;
            }
        }
        let m = (m + m.transpose()) * T::c(0.5);
        DynamicTerms { m, v, g, j_theta }
    }

    /// `M` from the 14 point masses (`sum m_k A_k^T A_k`): the reference the
    /// fast [`Dynamics::terms`] is tested against.
    pub fn mass_matrix_points(&self, theta: &Vector3<T>) -> Matrix3<T> {
        let c = self.configuration(theta);
        let (jac, _) = self.jacobians(&c);
        let masses = self.masses();
        let mut m = Matrix3::zeros();
        for k in 0..POINTS {
            m += jac[k].transpose() * jac[k] * masses[k];
        }
        m
    }

    /// `G` from the 14 point masses (`g sum m_k A_k^T e_z`).
    pub fn gravity_torque_points(&self, theta: &Vector3<T>) -> Vector3<T> {
        let c = self.configuration(theta);
        let (jac, _) = self.jacobians(&c);
        let masses = self.masses();
        let mut g = Vector3::zeros();
        for k in 0..POINTS {
            g += jac[k].transpose().column(2) * (masses[k] * self.gravity);
        }
        g
    }

    /// The inertia matrix `M(theta)` (kg m^2).
    pub fn mass_matrix(&self, theta: &Vector3<T>) -> Matrix3<T> {
        self.terms(&JointState::at_rest(*theta)).m
    }

    /// The gravity torques `G(theta) = dU/dtheta` (N m).
    pub fn gravity_torque(&self, theta: &Vector3<T>) -> Vector3<T> {
        self.terms(&JointState::at_rest(*theta)).g
    }

    /// The Coriolis matrix `C(theta, theta_dot)` from the Christoffel
    /// symbols of the first kind, `C_ij = sum_l Gamma_ijl theta_dot_l`, so
    /// that `V = C theta_dot` and `M_dot - 2 C` is skew-symmetric.
    pub fn coriolis_matrix(&self, state: &JointState<T>) -> Matrix3<T> {
        let c = self.configuration(&state.theta);
        let (jac, _) = self.jacobians(&c);
        let masses = self.masses();
        let mut cm = Matrix3::zeros();
        for col in 0..3 {
            let mut e = Vector3::zeros();
            e[col] = T::one();
            let q = self.accelerations(&c, &e, &state.theta_dot);
            let mut column = Vector3::zeros();
            for k in 0..POINTS {
                if masses[k] != T::zero() {
                    column += jac[k].transpose() * q[k] * masses[k];
                }
            }
            cm.set_column(col, &column);
        }
        cm
    }

    /// Kinetic energy `T = 1/2 theta_dot^T M theta_dot` (J).
    pub fn kinetic_energy(&self, state: &JointState<T>) -> T {
        let c = self.configuration(&state.theta);
        let v = self.velocities(&c, &state.theta_dot);
        let masses = self.masses();
        let mut t = T::zero();
        for k in 0..POINTS {
            t += masses[k] * v[k].norm_squared();
        }
        t * T::c(0.5)
    }

    /// Potential energy `U = g sum m_k z_k` (J), zero with the points in the
    /// base plane.
    pub fn potential_energy(&self, theta: &Vector3<T>) -> T {
        let c = self.configuration(theta);
        let masses = self.masses();
        let a = self.geometry.base_points();
        let mut u = T::zero();
        for k in 0..BODY {
            u += masses[k] * c.plat[k].z;
        }
        for i in 0..4 {
            let cyl = a[i] + c.s[i] * self.cylinder_com;
            let rod = c.ends[i / 2] - c.s[i] * self.rod_com;
            u += self.cylinder_mass * cyl.z + self.rod_mass * rod.z;
        }
        u * self.gravity
    }

    /// Inverse dynamics: the generalised torques `M theta_dd + V + G` that
    /// produce `theta_dd` at `state` (N m).
    pub fn inverse_dynamics(&self, state: &JointState<T>, theta_dd: &Vector3<T>) -> Vector3<T> {
        let t = self.terms(state);
        t.m * theta_dd + t.v + t.g
    }

    /// Forward dynamics: `theta_dd = M^-1 (tau - V - G)` for generalised
    /// torques `tau` (N m, already net of external torques).
    pub fn forward_dynamics(&self, state: &JointState<T>, tau: &Vector3<T>) -> Vector3<T> {
        let t = self.terms(state);
        solve_spd(&t.m, &(tau - t.v - t.g))
    }
}

/// Solves `m x = b` for a symmetric positive definite `m` (3x3 Cholesky,
/// written out); falls back to LU, then to zero, so it never returns NaN
/// for finite input.
pub fn solve_spd<T: Real>(m: &Matrix3<T>, b: &Vector3<T>) -> Vector3<T> {
    let l11 = m[(0, 0)];
    if l11 > T::zero() {
        let l11 = l11.core_sqrt();
        let l21 = m[(1, 0)] / l11;
        let l31 = m[(2, 0)] / l11;
        let d2 = m[(1, 1)] - l21 * l21;
        if d2 > T::zero() {
            let l22 = d2.core_sqrt();
            let l32 = (m[(2, 1)] - l31 * l21) / l22;
            let d3 = m[(2, 2)] - l31 * l31 - l32 * l32;
            if d3 > T::zero() {
                let l33 = d3.core_sqrt();
                let y1 = b.x / l11;
                let y2 = (b.y - l21 * y1) / l22;
                let y3 = (b.z - l31 * y1 - l32 * y2) / l33;
                let x3 = y3 / l33;
                let x2 = (y2 - l32 * x3) / l22;
                let x1 = (y1 - l21 * x2 - l31 * x3) / l11;
                return Vector3::new(x1, x2, x3);
            }
        }
    }
    m.lu().solve(b).unwrap_or_else(Vector3::zeros)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_parameters() {
        let g = Geometry::<f64>::default();
        let ok = DynamicsParams::default();
        let bad = [
            (
                DynamicsParams {
                    platform_mass: 0.0,
                    ..ok
                },
                DynamicsError::NotPositive("platform_mass"),
            ),
            (
                DynamicsParams {
                    rod_mass: -0.1,
                    ..ok
                },
                DynamicsError::Negative("rod_mass"),
            ),
            (
                DynamicsParams {
                    gravity: f64::NAN,
                    ..ok
                },
                DynamicsError::NotFinite("gravity"),
            ),
            (
                DynamicsParams {
                    platform_inertia: [1e-3, 1e-3, 3e-3],
                    ..ok
                },
                DynamicsError::InertiaNotPhysical,
            ),
        ];
        for (p, want) in bad {
            assert_eq!(Dynamics::new(g, &p), Err(want));
        }
        assert!(Dynamics::new(g, &ok.platform_only()).is_ok());
    }

    #[test]
    fn spd_solve_matches_lu() {
        let m = Matrix3::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0);
        let b = Vector3::new(1.0, -2.0, 0.5);
        let want = m.lu().solve(&b).unwrap();
        assert!((solve_spd(&m, &b) - want).norm() < 1e-14);
        let singular = Matrix3::zeros();
        assert_eq!(solve_spd(&singular, &b), Vector3::zeros());
    }

    #[test]
    fn platform_inertia_about_c_at_home() {
        // At home with no legs, M = E^T (I_c1 + m lp^2 diag(1,1,0)) E, E = I.
        let g = Geometry::<f64>::default();
        let p = DynamicsParams::default().platform_only();
        let d = Dynamics::new(g, &p).unwrap();
        let m = d.mass_matrix(&Vector3::zeros());
        let lp2 = 0.25 * 0.25;
        let want = Matrix3::from_diagonal(&Vector3::new(1e-3 + lp2, 1e-3 + lp2, 1.5e-3));
        assert!((m - want).norm() < 1e-15, "{m}");
    }

    #[test]
    fn entry_form_of_terms_equals_the_matrix_form() {
        // Same formulas, different rounding: agreement to round-off over
        // random states beyond the workspace (angles up to 1.2 rad, so the
        // sin/cos fallback path is covered too), with and without legs.
        let g = Geometry::<f64>::default();
        let mut next = crate::noise::lcg_uniform(5);
        for p in [
            DynamicsParams::default(),
            DynamicsParams::default().platform_only(),
        ] {
            let d = Dynamics::new(g, &p).unwrap();
            for _ in 0..2000 {
                let state = JointState {
                    theta: Vector3::new(next(), next(), next()) * 1.2,
                    theta_dot: Vector3::new(next(), next(), next()) * 5.0,
                };
                let (a, b) = (d.terms(&state), d.terms_matrix_form(&state));
                let close = |x: f64, y: f64, scale: f64| (x - y).abs() <= 1e-13 * scale;
                let sm = b.m.norm();
                let sv = b.v.norm().max(1e-3);
                let sg = b.g.norm().max(1e-3);
                for i in 0..9 {
                    assert!(close(a.m[i], b.m[i], sm), "M {state:?}");
                }
                for i in 0..3 {
                    assert!(close(a.v[i], b.v[i], sv), "V {state:?}");
                    assert!(close(a.g[i], b.g[i], sg), "G {state:?}");
                }
                for i in 0..12 {
                    assert!(close(a.j_theta[i], b.j_theta[i], 1.0), "J {state:?}");
                }
                assert_eq!(a.m, a.m.transpose());
            }
        }
    }
}
