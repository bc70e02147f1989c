//! sononav-volume: ultrasound volumes in and out, and the skin surface of a volume.
//!
//! - [`volume`]: a 3-D image (u8, u16, f32 voxels) and the geometry that places it in world
//!   space — origin, spacing and axes in millimetres, index (i, j, k) with i fastest.
//! - [`io`]: MetaImage (.mha/.mhd, incl. PLUS `.igs.mha` sequences), NRRD and NIfTI-1, read and
//!   written with their geometry as stored; malformed files are errors, never panics.
//! - [`skin`]: the skin z = f(x, y) of a z-up volume, as a [`scan_model::SkinMap`] in metres.
//!
//! The simulator images these volumes; the coordinator reads one only for its skin.

// Index loops over the three axes read closer to the maths than zipped iterators.
#![allow(clippy::needless_range_loop)]

pub mod io;
pub mod skin;
pub mod volume;

pub use volume::{Volume, Voxels};
