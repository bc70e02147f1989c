//! scan_model: the scan's vocabulary, shared by the simulator, the RL environment, the view
//! recognizer and the coordinator (DESIGN.md §1). Pure: no DDS, no imaging, no phantom.
//!
//! - [`geom`]: rigid transforms in metres — rotation matrices, unit quaternions, poses named by
//!   their frames (`world_from_probe`), tilt and the paper's pose distance (eq. 3).
//! - [`view`]: the standard views PSL, PSAP, TSP (one `FromStr`) and poses as files write them.
//! - [`action`]: the 10 probe-centric action primitives (paper III-B).
//! - [`step`]: the hierarchical step and its one [`StepConfig`] (5 mm / 5° shrinking by 1 on
//!   convergence, 120 steps).
//! - [`skin`] and [`probe`]: the skin surface z = f(x, y) (metres) and the probe on it — skin
//!   following, the 30° tilt limit, random upright starts.
//! - [`rng`]: the seeded generator whose state a checkpoint keeps.
//! - [`msg`]: poses to and from geometry_msgs/Pose.
//!
//! Poses are `world_from_probe` in metres (REP-103, world = robot base, z up); the probe's +z is
//! the beam, +y the array (image columns). Steps in mm and degrees, as the paper gives them.

// Index loops over the three axes read closer to the maths than zipped iterators.
#![allow(clippy::needless_range_loop)]

pub mod action;
pub mod geom;
pub mod msg;
pub mod probe;
pub mod rng;
pub mod skin;
pub mod step;
pub mod view;

pub use action::{Action, Outcome};
pub use geom::{Mat3, Pose, PoseError, Quat};
pub use probe::ProbeKinematics;
pub use rng::Rng;
pub use skin::SkinMap;
pub use step::{Convergence, HierarchicalStep, StepChange, StepConfig};
pub use view::{PoseEntry, StdView, UnknownView};

/// The navigation image (DESIGN.md §4): `SIZE` × `SIZE` pixels of `PIXEL_M` on the probe's y–z
/// plane, columns along the array (+y), rows along the beam (+z) from the probe face.
pub mod image {
    pub const SIZE: usize = 150;
    pub const PIXEL_M: f64 = 0.0005;
}

/// The fraction of non-zero pixels of an image: the coupling check (gel or air gives zeros).
pub fn nonzero_fraction(pixels: &[u8]) -> f64 {
    if pixels.is_empty() {
        return 0.0;
    }
    pixels.iter().filter(|&&p| p != 0).count() as f64 / pixels.len() as f64
}
