//! impedance_command: the robot command path (DESIGN.md §9).
//!
//! Inputs: target probe poses (`/probe/target_pose`, world = `lbr_link_0`, metres) and the
//! measured joints (`/lbr/state`, rad). Output: `/lbr/command/wrench` (lbr_fri_idl
//! LBRWrenchCommand: joint positions in rad, wrench in N / N·m in the flange frame) at the
//! driver's rate, and `/probe/pose` (FK of the measured joints).
//!
//! - [`guard`]: the safety checks; nothing that fails them is sent, holds included: every
//!   command against the *measured* joints of a fresh state (its own stamp, a commanding
//!   wrench session), the wrench against its bounds and rate, the contact force estimated
//!   from `external_torque`.
//! - [`commander`]: guard → IK (seeded from the measured joints) → velocity-limited joint
//!   interpolation from where the robot is + a ramped contact force; anything that forbids
//!   commanding → a hold with its reason.
//!
//! - [`node`]: the node's loop without DDS (inputs in, messages out) behind an `Io` trait.
//!
//! Kinematics (URDF, FK, IK) live in `sononav-kinematics`; the simulated robot in `sim_probe`.

pub mod commander;
pub mod guard;
pub mod node;

pub use commander::{CommandConfig, Commander, Tick};
pub use guard::{GuardConfig, Reject};
