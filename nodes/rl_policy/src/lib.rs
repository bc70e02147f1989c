//! rl_policy: the first agent — a DQN policy (SonoQNet) that moves the probe towards a
//! standard view (DESIGN.md §5, Li et al. 2022 III-B).
//!
//! - [`env`]: the navigation environment in process (no DDS): 4-frame observations, the 10
//!   actions through sim_probe's kinematics, the hierarchical step (5 mm / 5° down to 0), the
//!   reward with and without the acoustic-shadow term, termination, random starts, the
//!   supervised policy. Poses in metres, thresholds in mm and degrees. `VecNavEnv` steps
//!   several environments in lockstep with their exact maps computed in one batch.
//! - [`sonoqnet`]: the network in tch (N × 4 × S × S images in [0, 1] → N × 10 Q-values), and
//!   its inference form with BatchNorm folded in (what a loaded policy runs).
//! - [`replay`]: experience replay storing each frame once.
//! - [`dqn`]: DQN training (`paper` and `cpu` presets), exact checkpoints ([`ckpt`]: replay,
//!   optimiser, episodes, random stream), DAgger-style aggregated expert states, policy files.
//! - [`evaluate`]: the Table III protocol (3 random starts per test volume and view).
//! - [`dual`]: the dual-agent method in process — the coordinator's state machine over the
//!   environment, the policy and the recognizer as its agents (Table III's +DL rows).
//! - [`node`]: the node logic without DDS (`/us/image` → `/nav/q_values`).
//! - [`plot`]: training curves as PNG.
//! - [`roi_study`]: the ROI-selection study (correlation of Δc per ROI with progress).

pub mod ckpt;
pub mod dqn;
pub mod error;
pub use error::Error;
pub mod dual;
pub mod env;
pub mod evaluate;
pub mod node;
pub mod plot;
pub mod replay;
pub mod roi_study;
pub mod sonoqnet;
