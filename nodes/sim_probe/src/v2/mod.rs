//! Virtual patients v2 (DESIGN.md §4): a lumbar spine with levels and sides ([`anatomy`]),
//! scanned as the paper's volumes were — a simulated robotic transverse sweep with a convex
//! probe ([`bmode`]) — and reconstructed by [`crate::reconstruct`] with squared-distance-weighted
//! compounding. The reconstructed volume, its skin and the ground-truth views (defined on the
//! anatomy at the target level) are the patient.
//!
//! Inputs: a [`PhantomSpec`](crate::PhantomSpec) (seed, subject, session, size, target level).
//! Output: a [`Patient`]: volume (u8, mm geometry), skin (m), views (world_from_probe, m), the
//! body it was made of. World: x lateral, y cranial, z up, as v1.

pub mod anatomy;
pub mod bmode;

use crate::geom::{Mat3, Pose};
use crate::reconstruct::{Compounding, FanClip, ReconConfig, TrackedFrame, reconstruct_into};
use crate::spec::{PhantomSize, PhantomSpec};
use crate::volume::Volume;
use anatomy::{Body, Labels, Session, Subject};
use bmode::{Chain, ConvexProbe};
use scan_model::StdView;

/// v2 volume placement (mm): 175 × 250 × 137.5 mm, T12 to the sacrum along y.
pub const ORIGIN_MM: [f64; 3] = [350.0, -115.0, 0.0];
pub const EXTENT_MM: [f64; 3] = [175.0, 250.0, 137.5];

/// The grid of a size: voxel counts and spacing (mm).
pub fn grid(size: PhantomSize) -> ([usize; 3], f64) {
    match size {
        PhantomSize::Full => ([350, 500, 275], 0.5),
        PhantomSize::Small => ([175, 250, 138], 1.0),
    }
}

/// How the sweep is acquired.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepPlan {
    pub probe: ConvexProbe,
    pub chain: Chain,
    /// Lateral offsets of the parallel sweep lines from the spine (mm).
    pub lines_x: [f64; 3],
    /// Frame spacing along the spine (mm) and the frame's pixel size (mm).
    pub step: f64,
    pub pixel: f64,
    /// Neighbourhood radius of the squared-distance-weighted compounding, voxels.
    pub sdw_radius: f64,
}

impl SweepPlan {
    pub fn for_size(size: PhantomSize) -> SweepPlan {
        let (probe, step, pixel) = match size {
            PhantomSize::Full => (ConvexProbe::default(), 1.0, 0.5),
            PhantomSize::Small => (ConvexProbe { lines: 128, axial_step: 0.3, ..ConvexProbe::default() }, 1.0, 1.0),
        };
        // 1.3 mm: enough compounding that images near a view stay alike (README).
        let sdw_radius = match size {
            PhantomSize::Full => 2.6,
            PhantomSize::Small => 1.3,
        };
        SweepPlan { probe, chain: Chain::default(), lines_x: [-40.0, 0.0, 40.0], step, pixel, sdw_radius }
    }
    /// Frame size (columns, rows) covering the sector.
    pub fn frame_size(&self) -> (usize, usize) {
        let p = &self.probe;
        let half = (p.radius + p.depth) * p.half_angle_deg.to_radians().sin();
        let w = (2.0 * half / self.pixel).ceil() as usize + 1;
        let h = (p.depth / self.pixel).ceil() as usize + 1;
        (w, h)
    }
    /// Which pixels of a frame lie in the sector.
    pub fn mask(&self) -> Vec<bool> {
        let (w, h) = self.frame_size();
        bmode::ScanTable::new(&self.probe, w, h, self.pixel).mask
    }

    pub fn fan(&self) -> FanClip {
        let (w, _) = self.frame_size();
        let p = &self.probe;
        FanClip {
            origin: [(w as f64 - 1.0) / 2.0, -p.radius / self.pixel],
            radius: [p.radius / self.pixel, (p.radius + p.depth) / self.pixel],
            angles_deg: [-p.half_angle_deg, p.half_angle_deg],
        }
    }
}

/// A transverse probe pose (mm) on the skin at (x, y): array along world +x, beam down.
pub fn transverse_pose(body: &Body, x: f64, y: f64) -> Pose {
    let r = Mat3::from_columns([0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]);
    Pose::new(r, [x, y, body.skin(x, y)])
}

/// The ImageToReference (row-major 4×4, pixels → world mm) of a frame at `world_from_probe`
/// (mm): columns along the probe's y centred on its axis, rows down its z from the face.
pub fn image_to_world(world_from_probe: &Pose, width: usize, pixel: f64) -> [f64; 16] {
    let r = world_from_probe.rotation;
    let (cx, cy, cz) = (r.col(0), r.col(1), r.col(2));
    let c0 = (width as f64 - 1.0) / 2.0;
    let t = world_from_probe.transform_point([0.0, -c0 * pixel, 0.0]);
    let mut m = [0.0; 16];
    for a in 0..3 {
        m[a * 4] = cy[a] * pixel;
        m[a * 4 + 1] = cz[a] * pixel;
        m[a * 4 + 2] = cx[a] * pixel;
        m[a * 4 + 3] = t[a];
    }
    m[15] = 1.0;
    m
}

/// The poses (mm) of the patient's transverse sweep: parallel lines along the spine from T12
/// to the sacrum, frames `plan.step` apart, the probe upright on the skin.
pub fn sweep_poses(body: &Body, labels: &Labels, plan: &SweepPlan) -> Vec<Pose> {
    let x0 = body.centre[0] + body.subject.spine_x;
    let (y_lo, y_hi) = (labels.origin[1] + 2.0, labels.origin[1] + (labels.dims[1] - 1) as f64 * labels.spacing - 2.0);
    let n = ((y_hi - y_lo) / plan.step).floor() as usize + 1;
    plan.lines_x
        .iter()
        .flat_map(|dx| (0..n).map(move |k| (x0 + dx, y_lo + k as f64 * plan.step)))
        .map(|(x, y)| transverse_pose(body, x, y))
        .collect()
}

/// Frames (pose in mm, 8-bit image) at `poses` through `medium`, on up to `threads` threads;
/// the result does not depend on their number. `seed` fixes the tissue's scatterers.
pub fn simulate_frames(
    medium: &dyn bmode::Medium,
    poses: &[Pose],
    plan: &SweepPlan,
    seed: u64,
    threads: usize,
) -> Vec<(Pose, Vec<u8>)> {
    let (w, h) = plan.frame_size();
    let table = bmode::ScanTable::new(&plan.probe, w, h, plan.pixel);
    let mut out: Vec<Option<(Pose, Vec<u8>)>> = vec![None; poses.len()];
    let per = poses.len().div_ceil(threads.clamp(1, 64)).max(1);
    std::thread::scope(|s| {
        for (c, chunk) in out.chunks_mut(per).enumerate() {
            let table = &table;
            s.spawn(move || {
                for (i, slot) in chunk.iter_mut().enumerate() {
                    let k = c * per + i;
                    let f = bmode::simulate(medium, &poses[k], &plan.probe, &plan.chain, seed, seed ^ (k as u64 + 1));
                    *slot = Some((poses[k], table.convert(&f, &plan.chain)));
                }
            });
        }
    });
    out.into_iter().map(|f| f.expect("every frame simulated")).collect()
}

/// The patient's sweep (the session's gain applied).
pub fn sweep(body: &Body, labels: &Labels, plan: &SweepPlan, threads: usize) -> Vec<(Pose, Vec<u8>)> {
    let plan = SweepPlan {
        chain: Chain { gain_db: plan.chain.gain_db + 20.0 * body.session.gain.log10(), ..plan.chain },
        ..*plan
    };
    let poses = sweep_poses(body, labels, &plan);
    simulate_frames(labels, &poses, &plan, body.subject.texture_seed, threads)
}

/// The frames reconstructed on the patient's grid with squared-distance-weighted compounding.
pub fn reconstruct_sweep(
    frames: &[(Pose, Vec<u8>)],
    plan: &SweepPlan,
    origin: [f64; 3],
    dims: [usize; 3],
    spacing: f64,
) -> Result<Volume, crate::SimError> {
    let (w, h) = plan.frame_size();
    let mats: Vec<[f64; 16]> = frames.iter().map(|(p, _)| image_to_world(p, w, plan.pixel)).collect();
    let tracked: Vec<TrackedFrame> = frames
        .iter()
        .zip(&mats)
        .map(|((_, img), m)| TrackedFrame { pixels: img, width: w, height: h, image_to_reference: *m })
        .collect();
    let cfg = ReconConfig {
        spacing: [spacing; 3],
        compounding: Compounding::SquaredDistance,
        fan: Some(plan.fan()),
        sdw_radius: plan.sdw_radius,
        ..ReconConfig::default()
    };
    let r = reconstruct_into(&tracked, &cfg, origin, dims)?;
    Ok(r.volume)
}

/// A generated v2 patient before the skin and the views are attached.
pub struct Patient {
    pub body: Body,
    pub volume: Volume,
}

/// The body of a spec (anatomy and session; no imaging).
pub fn body(spec: &PhantomSpec) -> Body {
    let subject = Subject::of(spec.seed, spec.subject);
    let session = Session::of_session(spec.seed, spec.subject, spec.session);
    Body::new(subject, session, [ORIGIN_MM[0] + EXTENT_MM[0] / 2.0, 0.0], EXTENT_MM[2] - 22.0)
}

/// Rasterises, sweeps and reconstructs a patient.
pub fn generate(spec: &PhantomSpec, threads: usize) -> Result<Patient, crate::SimError> {
    let body = body(spec);
    let (dims, sp) = grid(spec.size);
    let labels = Labels::rasterise(&body, dims, sp, ORIGIN_MM);
    let plan = SweepPlan::for_size(spec.size);
    let frames = sweep(&body, &labels, &plan, threads);
    let volume = reconstruct_sweep(&frames, &plan, ORIGIN_MM, dims, sp)?;
    Ok(Patient { body, volume })
}

/// Interspaces and spinous processes are counted 1 = L1(–L2) … 5 = L5(–S1); 0 = T12(–L1).
pub const MAX_LEVEL: u8 = 5;

/// Which side: +1 = the patient's left (world +x), −1 = right.
pub type Side = f64;

/// Where a view lies in the anatomy: (x, y) mm on the skin and the yaw (rad) of the probe's
/// array from world +y. `level`: the interspace L_level–L_(level+1) for PSL / PSAP, the
/// spinous process of L_level for TSP.
pub fn view_site(body: &Body, view: StdView, level: u8, side: Side) -> (f64, f64, f64) {
    let i = level.min(MAX_LEVEL) as usize; // index into T12 … L5
    let pl = &body.vertebrae[i];
    let l = &body.subject.levels[i];
    let f = if side > 0.0 { body.subject.left[i] } else { body.subject.right[i] };
    let (_, down) = body.laminae()[i];
    let down = down + if side > 0.0 { body.subject.left_shift[i] } else { body.subject.right_shift[i] };
    let window = -down - 0.5 * l.window_height;
    let local = match view {
        // Over the lamina's centre line at the interlaminar window below this level.
        StdView::Psl => [side * psl_offset(l, f), window, 0.0],
        // Over the facet joint between this level's inferior and the next's superior process.
        StdView::Psap => [side * 0.5 * l.facet_width * f, window, 0.0],
        // Over the spinous process's tip (set below).
        StdView::Tsp => [0.0; 3],
    };
    let p = if view == StdView::Tsp { body.spinous_axis(i).1 } else { pl.to_world(local) };
    // The spine's cranial direction projected on the horizontal gives the sagittal yaw.
    let v = pl.rotation.col(1);
    let yaw = (-v[0]).atan2(v[1]);
    let yaw = if view == StdView::Tsp { yaw - std::f64::consts::FRAC_PI_2 } else { yaw };
    (p[0], p[1], yaw)
}

/// Lateral offset (mm) of the PSL line from the midline: over the lamina, medial to the
/// articular processes.
pub fn psl_offset(l: &anatomy::Morphometry, side_factor: f64) -> f64 {
    0.5 * l.sp_thickness + 0.4 * l.lamina_width * side_factor
}

/// The ground-truth pose (m) of a view on a patient's skin.
pub fn view_pose(body: &Body, kin: &crate::ProbeKinematics, view: StdView, level: u8, side: Side) -> Pose {
    let (x, y, yaw) = view_site(body, view, level, side);
    kin.upright(x / 1000.0, y / 1000.0, yaw)
}

/// SSIM of a view's reference image to its look-alikes on one patient.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LookAlikes {
    pub view: StdView,
    /// The same view one level up (cranial) and down (caudal).
    pub up: f64,
    pub down: f64,
    /// PSL / PSAP: the mirror pose across the midline.
    pub mirror: Option<f64>,
}

/// Bumped whenever the anatomy, the imaging or the reconstruction changes what a spec makes,
/// so cached volumes of older versions are not reused.
pub const VERSION: u32 = 8;

/// The cache file of a spec's volume in `dir` (the target level does not change the volume).
pub fn cache_path(dir: &std::path::Path, spec: &PhantomSpec) -> std::path::PathBuf {
    let size = match spec.size {
        PhantomSize::Full => "full",
        PhantomSize::Small => "small",
    };
    dir.join(format!("v2.{VERSION}-seed{}-subject{}-session{}-{size}.mha", spec.seed, spec.subject, spec.session))
}

/// A v2 patient's volume from the cache in `dir`, or generated (on `threads` threads) and
/// written there first (through a temporary file, so a concurrent reader never sees half of it).
pub fn cached_volume(spec: &PhantomSpec, dir: &std::path::Path, threads: usize) -> Result<Volume, crate::SimError> {
    let path = cache_path(dir, spec);
    if path.exists() {
        return crate::io::read_volume(&path).map_err(|e| crate::SimError::from(e).of("cached volume"));
    }
    let p = generate(spec, threads)?;
    std::fs::create_dir_all(dir).map_err(|source| crate::SimError::Io { path: dir.into(), source })?;
    let tmp = path.with_extension(format!("tmp{}.mha", std::process::id()));
    crate::io::write_volume(&tmp, &p.volume, true)?;
    std::fs::rename(&tmp, &path).map_err(|source| crate::SimError::Io { path: path.clone(), source })?;
    Ok(p.volume)
}
