//! sim_probe: virtual patients and the simulated ultrasound probe (DESIGN.md §3–§4).
//!
//! - [`io`], [`volume`], [`skin`]: volume files and the skin surface (crate `sononav-volume`).
//! - [`phantom`]: the seeded procedural lumbar-spine phantom (subjects, sessions, L1–L5,
//!   ground-truth PSL/PSAP/TSP poses); `PhantomSpec::model` picks v1 or v2.
//! - [`v2`]: virtual patients v2 — morphometric T12–sacrum anatomy, a convex-probe B-mode
//!   model, a simulated robotic transverse sweep reconstructed with squared-distance weights.
//! - [`realism`]: image statistics (speckle, shadows, zeros, depth profile) for comparing
//!   simulated and real frames.
//! - [`skin`]: the skin surface z = f(x, y) of a z-up volume (metres).
//! - [`imaging`]: a 150×150 image at 0.5 mm/px on the probe's y–z plane, trilinear, zero
//!   outside, optional fan mask; a fast [`imaging::Slicer`] (AVX-512, AVX2 with the same bytes,
//!   or scalar, chosen at run time) and a per-pixel reference.
//! - [`kinematics`]: actions, skin following and the step rule (crate `scan_model`), tested on phantoms.
//! - [`ssim`]: SSIM as DESIGN.md §3 defines it.
//! - [`sweep`]: sweep planning — a raster of upright poses, guard-sized steps between poses.
//! - [`benchmark`]: the seeded benchmark split (25 training, 8 intra-, 8 inter-subject volumes).
//! - [`node`]: the sim_probe node's logic without DDS (`/probe/target_pose` in, `/us/image_raw`
//!   and `/probe/pose` out).
//!
//! Poses are `world_from_probe` in metres (REP-103, world = robot base, z up); the probe's +z is
//! the beam, +y the array (image columns), image row = depth.

// Index loops over the three axes read closer to the maths than zipped iterators.
#![allow(clippy::needless_range_loop)]

/// The scan model's geometry and the volume crate's files, under their old paths here.
pub use scan_model::geom;
pub use sononav_volume::{io, skin, volume};
pub mod benchmark;
pub mod error;
pub mod imaging;
pub mod kinematics;
pub mod node;
pub mod noise;
pub mod patient;
pub mod phantom;
pub mod preview;
pub mod realism;
pub mod reconstruct;
pub mod robot;
pub mod spec;
pub mod ssim;
pub mod sweep;
pub mod v2;

pub use error::SimError;
pub use geom::{Mat3, Pose, Quat};
pub use imaging::{ImagingParams, Slicer};
pub use phantom::{Phantom, PhantomModel, PhantomSize, PhantomSpec};
pub use scan_model::StdView;
pub use scan_model::{Action, Outcome, ProbeKinematics};
pub use skin::SkinMap;
pub use volume::{Volume, Voxels};
