//! What a virtual patient is made from: the model (v1, v2), the size, the seeded subject and
//! session, the target level, and a session's rigid and smooth changes to its subject.

use serde::{Deserialize, Serialize};

/// Volume resolution: `Full` = 350×400×275 voxels at 0.5 mm (the paper's size); `Small` =
/// the same 175×200×137.5 mm at 1 mm, for tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PhantomSize {
    #[default]
    Full,
    Small,
}

/// Which virtual patient model: `v1` = the geometric phantom the shipped models were trained
/// on; `v2` = the morphometric spine scanned by a simulated robotic sweep ([`crate::v2`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PhantomModel {
    #[default]
    V1,
    V2,
}

impl std::str::FromStr for PhantomModel {
    type Err = crate::SimError;
    fn from_str(s: &str) -> Result<PhantomModel, crate::SimError> {
        match s {
            "v1" => Ok(PhantomModel::V1),
            "v2" => Ok(PhantomModel::V2),
            _ => Err(crate::SimError::Invalid(format!("unknown phantom model {s:?} (v1 or v2)"))),
        }
    }
}

/// Which phantom to make.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PhantomSpec {
    pub seed: u64,
    pub subject: u32,
    pub session: u32,
    pub size: PhantomSize,
    /// Target interspace: 1 = L1–L2 … 4 = L4–L5 (default 3, L3–L4).
    pub target_level: u8,
    /// Written only for v2, so v1 files read and write as before.
    #[serde(default, skip_serializing_if = "is_v1")]
    pub model: PhantomModel,
}

pub(crate) fn is_v1(m: &PhantomModel) -> bool {
    *m == PhantomModel::V1
}

impl Default for PhantomSpec {
    fn default() -> Self {
        PhantomSpec {
            seed: 0,
            subject: 0,
            session: 0,
            size: PhantomSize::Full,
            target_level: 3,
            model: PhantomModel::V1,
        }
    }
}

/// A session's changes to its subject.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SessionChange {
    pub offset: [f64; 2],
    pub yaw_deg: f64,
    pub deform_mm: f64,
    pub deform_phase: [f64; 2],
    pub gain: f64,
}
