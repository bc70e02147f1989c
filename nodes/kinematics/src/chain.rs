//! Serial-chain kinematics from a URDF: forward kinematics, the geometric Jacobian and
//! damped least-squares inverse kinematics with joint limits and a null-space pull towards
//! the seed. Metres and radians; poses are `base_from_link`.

use crate::geom::{Mat3, Pose, Vec3, cross, scale, sub};
use std::path::Path;

/// Joints of the arm.
pub const DOF: usize = 7;
pub type Joints = [f64; DOF];

#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    pub name: String,
    /// The link it moves.
    pub child: String,
    /// parent_from_joint at q = 0.
    pub origin: Pose,
    /// Unit axis in the joint frame.
    pub axis: Vec3,
    pub lower: f64,
    pub upper: f64,
    /// rad/s.
    pub velocity: f64,
}

/// `urdf/iiwa7_probe.urdf` as shipped.
pub const IIWA7_PROBE_URDF: &str = include_str!("../../../urdf/iiwa7_probe.urdf");

/// The arm (base → flange) and the fixed tool (flange → probe).
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    pub base: String,
    pub joints: Vec<Joint>,
    /// last_link_from_flange (fixed joints between the last revolute joint and the flange).
    pub flange: Pose,
    pub flange_link: String,
    /// flange_from_probe: the probe calibration.
    pub calibration: Pose,
    pub probe_link: String,
}

#[derive(Debug, thiserror::Error)]
pub enum ChainError {
    #[error("{path}: {msg}")]
    Urdf { path: String, msg: String },
    #[error("chain from {0} to {1}: {2}")]
    Chain(String, String, String),
}

fn rpy(r: [f64; 3]) -> Mat3 {
    let rx = Mat3::from_axis_angle([1.0, 0.0, 0.0], r[0]);
    let ry = Mat3::from_axis_angle([0.0, 1.0, 0.0], r[1]);
    let rz = Mat3::from_axis_angle([0.0, 0.0, 1.0], r[2]);
    rz.mul(&ry).mul(&rx)
}

fn origin(p: &urdf_rs::Pose) -> Pose {
    Pose::new(rpy([p.rpy[0], p.rpy[1], p.rpy[2]]), [p.xyz[0], p.xyz[1], p.xyz[2]])
}

impl Chain {
    /// Reads `base` → `flange` (7 revolute joints) → `probe` from a URDF file.
    pub fn from_urdf_file(path: &Path, base: &str, flange: &str, probe: &str) -> Result<Chain, ChainError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ChainError::Urdf { path: path.display().to_string(), msg: e.to_string() })?;
        Chain::from_urdf_str(&text, base, flange, probe)
            .map_err(|e| ChainError::Urdf { path: path.display().to_string(), msg: e.to_string() })
    }

    pub fn from_urdf_str(text: &str, base: &str, flange: &str, probe: &str) -> Result<Chain, ChainError> {
        let robot = urdf_rs::read_from_string(text)
            .map_err(|e| ChainError::Urdf { path: "<urdf>".into(), msg: e.to_string() })?;
        // Walk from the tip up to the base through each link's parent joint.
        let parent_joint = |link: &str| robot.joints.iter().find(|j| j.child.link == link);
        let mut path = vec![];
        let mut link = probe.to_string();
        while link != base {
            let j = parent_joint(&link).ok_or_else(|| {
                ChainError::Chain(base.into(), probe.into(), format!("link {link} has no parent joint"))
            })?;
            path.push(j);
            link = j.parent.link.clone();
            if path.len() > 64 {
                return Err(ChainError::Chain(base.into(), probe.into(), "loop in the joint tree".into()));
            }
        }
        path.reverse();
        let mut joints = vec![];
        // Fixed joints before a revolute one fold into its origin; after the last revolute
        // joint they form the flange offset, and past the flange the probe calibration.
        let mut pending = Pose::IDENTITY;
        let mut flange_pose = None;
        for j in path {
            match &j.joint_type {
                urdf_rs::JointType::Revolute => {
                    if flange_pose.is_some() {
                        return Err(ChainError::Chain(
                            base.into(),
                            probe.into(),
                            format!("revolute joint {} past the flange", j.name),
                        ));
                    }
                    let a = [j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]];
                    joints.push(Joint {
                        name: j.name.clone(),
                        child: j.child.link.clone(),
                        origin: pending.compose(&origin(&j.origin)),
                        axis: crate::geom::normalize(a),
                        lower: j.limit.lower,
                        upper: j.limit.upper,
                        velocity: j.limit.velocity,
                    });
                    pending = Pose::IDENTITY;
                }
                urdf_rs::JointType::Fixed => {
                    pending = pending.compose(&origin(&j.origin));
                    if j.child.link == flange {
                        flange_pose = Some(pending);
                        pending = Pose::IDENTITY;
                    }
                }
                other => {
                    return Err(ChainError::Chain(base.into(), probe.into(), format!("joint {} is {other:?}", j.name)));
                }
            }
        }
        let calibration = pending;
        if joints.len() != DOF {
            return Err(ChainError::Chain(
                base.into(),
                probe.into(),
                format!("{} revolute joints, {DOF} expected", joints.len()),
            ));
        }
        let Some(flange_pose) = flange_pose else {
            return Err(ChainError::Chain(
                base.into(),
                probe.into(),
                format!("{flange} is not on the chain past the arm"),
            ));
        };
        Ok(Chain {
            base: base.into(),
            joints,
            flange: flange_pose,
            flange_link: flange.into(),
            calibration,
            probe_link: probe.into(),
        })
    }

    /// The sononav default: `urdf/iiwa7_probe.urdf` as shipped (embedded at build time).
    pub fn iiwa7_probe() -> Chain {
        Chain::from_urdf_str(IIWA7_PROBE_URDF, "lbr_link_0", "lbr_link_ee", "probe").expect("the shipped URDF is valid")
    }

    pub fn lower(&self) -> Joints {
        std::array::from_fn(|i| self.joints[i].lower)
    }
    pub fn upper(&self) -> Joints {
        std::array::from_fn(|i| self.joints[i].upper)
    }
    pub fn velocity(&self) -> Joints {
        std::array::from_fn(|i| self.joints[i].velocity)
    }

    pub fn within_limits(&self, q: &Joints) -> bool {
        q.iter().zip(&self.joints).all(|(v, j)| v.is_finite() && *v >= j.lower && *v <= j.upper)
    }

    /// base_from_flange and, per joint, its world axis and position.
    fn frames(&self, q: &Joints) -> (Pose, [(Vec3, Vec3); DOF]) {
        let mut t = Pose::IDENTITY;
        let mut axes = [([0.0; 3], [0.0; 3]); DOF];
        for (i, j) in self.joints.iter().enumerate() {
            t = t.compose(&j.origin);
            axes[i] = (t.rotation.apply(j.axis), t.translation);
            t = t.compose(&Pose::new(Mat3::from_axis_angle(j.axis, q[i]), [0.0; 3]));
        }
        (t.compose(&self.flange), axes)
    }

    /// The moving part of the tf2 tree at `q`: (parent, child, parent_from_child) per joint.
    pub fn joint_transforms(&self, q: &Joints) -> Vec<(String, String, Pose)> {
        let mut parent = self.base.clone();
        self.joints
            .iter()
            .zip(q)
            .map(|(j, qi)| {
                let t = j.origin.compose(&Pose::new(Mat3::from_axis_angle(j.axis, *qi), [0.0; 3]));
                let out = (parent.clone(), j.child.clone(), t);
                parent = j.child.clone();
                out
            })
            .collect()
    }

    /// The fixed part: last arm link → flange → probe.
    pub fn static_transforms(&self) -> Vec<(String, String, Pose)> {
        let last = self.joints.last().map_or(self.base.clone(), |j| j.child.clone());
        vec![
            (last, self.flange_link.clone(), self.flange),
            (self.flange_link.clone(), self.probe_link.clone(), self.calibration),
        ]
    }

    /// base_from_flange.
    pub fn fk_flange(&self, q: &Joints) -> Pose {
        self.frames(q).0
    }

    /// base_from_probe.
    pub fn fk(&self, q: &Joints) -> Pose {
        self.fk_flange(q).compose(&self.calibration)
    }

    /// The 6×7 geometric Jacobian of the probe frame (rows: linear xyz, angular xyz).
    pub fn jacobian(&self, q: &Joints) -> [[f64; DOF]; 6] {
        let (flange, axes) = self.frames(q);
        let tip = flange.compose(&self.calibration).translation;
        let mut j = [[0.0; DOF]; 6];
        for (i, (z, p)) in axes.iter().enumerate() {
            let v = cross(*z, sub(tip, *p));
            for r in 0..3 {
                j[r][i] = v[r];
                j[r + 3][i] = z[r];
            }
        }
        j
    }
}

/// Rotation error as a rotation vector: R_target · R_currentᵀ.
pub fn rotation_error(target: &Mat3, current: &Mat3) -> Vec3 {
    let r = target.mul(&current.transpose());
    let q = r.to_quat();
    let s = (q.x * q.x + q.y * q.y + q.z * q.z).sqrt();
    if s < 1e-12 {
        return [0.0; 3];
    }
    let angle = 2.0 * s.atan2(q.w);
    scale([q.x, q.y, q.z], angle / s)
}

/// IK settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkParams {
    pub max_iterations: usize,
    /// Damping λ of (J Jᵀ + λ² I).
    pub damping: f64,
    pub tolerance_m: f64,
    pub tolerance_rad: f64,
    /// Gain of the null-space pull towards the seed.
    pub null_gain: f64,
}

impl Default for IkParams {
    fn default() -> Self {
        IkParams { max_iterations: 300, damping: 0.02, tolerance_m: 1e-5, tolerance_rad: 1e-5, null_gain: 0.1 }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IkError {
    #[error("no solution within {iterations} iterations (residual {residual_m:.2e} m, {residual_rad:.2e} rad)")]
    NoConvergence { iterations: usize, residual_m: f64, residual_rad: f64 },
    #[error("target or seed is not finite")]
    NonFinite,
}

/// Solves a 6×6 system by Gaussian elimination with partial pivoting.
fn solve6(mut a: [[f64; 6]; 6], mut b: [f64; 6]) -> Option<[f64; 6]> {
    for c in 0..6 {
        let p = (c..6).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[p][c].abs() < 1e-14 {
            return None;
        }
        a.swap(c, p);
        b.swap(c, p);
        for r in c + 1..6 {
            let f = a[r][c] / a[c][c];
            for k in c..6 {
                a[r][k] -= f * a[c][k];
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = [0.0; 6];
    for r in (0..6).rev() {
        let s: f64 = (r + 1..6).map(|k| a[r][k] * x[k]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    Some(x)
}

impl Chain {
    /// Joints that put the probe at `target`, starting from `seed` (the measured joints),
    /// within the joint limits, preferring the seed's configuration in the null space.
    pub fn ik(&self, target: &Pose, seed: &Joints, p: &IkParams) -> Result<Joints, IkError> {
        if !target.is_finite() || seed.iter().any(|v| !v.is_finite()) {
            return Err(IkError::NonFinite);
        }
        let (lo, hi) = (self.lower(), self.upper());
        let mut q: Joints = std::array::from_fn(|i| seed[i].clamp(lo[i], hi[i]));
        let (mut ep, mut er) = (f64::INFINITY, f64::INFINITY);
        for _ in 0..p.max_iterations {
            let cur = self.fk(&q);
            let e_p = sub(target.translation, cur.translation);
            let e_r = rotation_error(&target.rotation, &cur.rotation);
            ep = crate::geom::norm(e_p);
            er = crate::geom::norm(e_r);
            if ep < p.tolerance_m && er < p.tolerance_rad {
                return Ok(q);
            }
            let e = [e_p[0], e_p[1], e_p[2], e_r[0], e_r[1], e_r[2]];
            let j = self.jacobian(&q);
            // dq = Jᵀ (J Jᵀ + λ² I)⁻¹ e, plus the seed pull projected by (I − Jᵀ(JJᵀ+λ²I)⁻¹J).
            // Damping shrinks with the error: robust far away, fast convergence near the goal.
            let lambda = p.damping * ((ep + 0.1 * er) / 1e-2).clamp(0.05, 1.0);
            let mut jjt = [[0.0; 6]; 6];
            for r in 0..6 {
                for c in 0..6 {
                    jjt[r][c] =
                        (0..DOF).map(|k| j[r][k] * j[c][k]).sum::<f64>() + if r == c { lambda * lambda } else { 0.0 };
                }
            }
            let Some(y) = solve6(jjt, e) else { break };
            let mut dq: Joints = std::array::from_fn(|k| (0..6).map(|r| j[r][k] * y[r]).sum());
            // The seed pull fades near the goal: the damped projection leaks a little of it
            // into the task space, which would otherwise stall the last digits.
            let fade = ((ep + 0.1 * er) / 1e-3).min(1.0);
            let pull: Joints = std::array::from_fn(|k| p.null_gain * fade * (seed[k] - q[k]));
            let jp: [f64; 6] = std::array::from_fn(|r| (0..DOF).map(|k| j[r][k] * pull[k]).sum());
            if let Some(z) = solve6(jjt, jp) {
                for k in 0..DOF {
                    dq[k] += pull[k] - (0..6).map(|r| j[r][k] * z[r]).sum::<f64>();
                }
            }
            // Limit the step so the linearisation holds.
            let n = dq.iter().map(|v| v * v).sum::<f64>().sqrt();
            let s = if n > 0.3 { 0.3 / n } else { 1.0 };
            for k in 0..DOF {
                q[k] = (q[k] + s * dq[k]).clamp(lo[k], hi[k]);
            }
        }
        Err(IkError::NoConvergence { iterations: p.max_iterations, residual_m: ep, residual_rad: er })
    }
}

/// Moves `from` towards `to` with no joint faster than `fraction` of its velocity limit over
/// `dt` seconds.
pub fn step_towards(chain: &Chain, from: &Joints, to: &Joints, dt: f64, fraction: f64) -> Joints {
    std::array::from_fn(|i| {
        let max = chain.joints[i].velocity * fraction * dt;
        from[i] + (to[i] - from[i]).clamp(-max, max)
    })
}
