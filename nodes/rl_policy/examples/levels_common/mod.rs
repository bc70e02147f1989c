//! What the level examples share: the v2 patients of a split, their images, and which side
//! each view's goal is on. Each example uses a part of it.
#![allow(dead_code)]
use sim_probe::benchmark::{Split, volumes_of};
use sim_probe::{
    ImagingParams, Phantom, PhantomModel, PhantomSize, PhantomSpec, Pose, ProbeKinematics, Slicer, StdView,
};

pub struct Patient {
    pub spec: PhantomSpec,
    pub ph: Phantom,
    pub kin: ProbeKinematics,
}

/// The split's v2 patients, from `data/cache` (made there on first use).
pub fn patients(split: Split) -> impl Iterator<Item = Patient> {
    volumes_of(PhantomModel::V2, split, 0, PhantomSize::Full).into_iter().map(|spec| {
        let ph = Phantom::generate_cached(&spec, std::path::Path::new("data/cache")).expect("v2 volume");
        let kin = ProbeKinematics::new(ph.skin.clone());
        Patient { spec, ph, kin }
    })
}

impl Patient {
    /// The probe upright on the skin at (x, y, yaw) and its image, for `coordinator::levels`.
    pub fn imager<'a>(
        &'a self,
        slicer: &'a Slicer,
        params: &'a ImagingParams,
    ) -> impl Fn(f64, f64, f64) -> (Pose, Vec<u8>) + Copy + 'a {
        move |x, y, yaw| {
            let p = self.kin.upright(x, y, yaw);
            (p, slicer.slice(&p, params))
        }
    }

    /// The side (+1 / −1) of the body the view's goal is on.
    pub fn goal_side(&self, view: StdView) -> f64 {
        let body = self.ph.body.as_ref().expect("a v2 patient");
        let goal = self.ph.view(view);
        [1.0, -1.0]
            .into_iter()
            .find(|&sd| {
                sim_probe::v2::view_pose(body, &self.kin, view, self.spec.target_level, sd).distance(&goal).0 < 1e-6
            })
            .unwrap_or(1.0)
    }
}
