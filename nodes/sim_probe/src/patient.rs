//! The patient a node works on: a volume file (its skin extracted at a threshold) or, when no
//! file is named, the seeded procedural phantom. sim_probe and the coordinator load the same
//! patient this way, so the coordinator's skin following matches the simulated one.

use crate::phantom::{Phantom, PhantomSpec};
use crate::{Pose, SkinMap, StdView, Volume};
use std::path::Path;

pub struct LoadedPatient {
    pub volume: Volume,
    pub skin: SkinMap,
    /// The ground-truth views (phantom only).
    pub views: Option<[Pose; 3]>,
}

/// `volume` empty → the phantom of `spec`; else the file (any format `io::read_volume` reads).
pub fn load(volume: &str, spec: &PhantomSpec, skin_threshold: f64) -> Result<LoadedPatient, crate::SimError> {
    if volume.is_empty() {
        let ph = Phantom::generate(spec)?;
        let views = [StdView::Psl, StdView::Psap, StdView::Tsp].map(|v| ph.view(v));
        return Ok(LoadedPatient { volume: ph.volume, skin: ph.skin, views: Some(views) });
    }
    let v = crate::io::read_volume(Path::new(volume)).map_err(|e| crate::SimError::from(e).of(volume))?;
    let skin = crate::skin::extract(&v, skin_threshold, 0.002)
        .map_err(|e| crate::SimError::from(e).of(format!("the skin of {volume}")))?;
    Ok(LoadedPatient { volume: v, skin, views: None })
}
