//! The procedural lumbar-spine phantom (DESIGN.md §4): seeded and deterministic. A *subject*
//! fixes the anatomy (vertebral size and pitch, depth, lordosis, fat, skin curvature, tissue
//! texture); a *session* of a subject adds a small rigid offset, a smooth deformation and a
//! gain change. L1–L5 carry spinous processes, laminae, articular and transverse processes and
//! bodies; bone surfaces facing the probe are bright and shadow everything below; soft tissue
//! has layered speckle (skin, fat with septa, fascia, muscle with fibres); gel above the skin
//! is 0. Ground-truth PSL, PSAP and TSP poses come with it. Internal lengths are millimetres;
//! poses are metres.

use crate::SimError;
use crate::geom::{Mat3, Pose};
use crate::imaging::{ImagingParams, Slicer};
use crate::kinematics::ProbeKinematics;
use crate::noise::{Rng, mix, value3};
use crate::skin::SkinMap;
use crate::volume::{Volume, Voxels};
use serde::{Deserialize, Serialize};

pub use scan_model::{PoseEntry, StdView};

use crate::spec::is_v1;
pub use crate::spec::{PhantomModel, PhantomSize, PhantomSpec, SessionChange};

/// A subject's anatomy (mm unless named otherwise).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Anatomy {
    pub scale: f64,
    pub pitch: f64,
    pub lamina_depth: f64,
    pub sp_height: f64,
    pub lordosis: f64,
    pub spine_lordosis: f64,
    pub fat: f64,
    pub skin_curvature: f64,
    pub spine_x: f64,
    pub texture_seed: u64,
}

/// A generated virtual patient.
#[derive(Debug, Clone)]
pub struct Phantom {
    pub spec: PhantomSpec,
    pub anatomy: Anatomy,
    pub session: SessionChange,
    pub volume: Volume,
    pub skin: SkinMap,
    /// world_from_probe of PSL, PSAP, TSP.
    pub views: [(StdView, Pose); 3],
    /// v2: the body the volume was scanned from (levels, sides, placements).
    pub body: Option<Box<crate::v2::anatomy::Body>>,
}

/// World placement of the phantom volume (mm): the patient lies in front of the robot base.
pub const ORIGIN_MM: [f64; 3] = [350.0, -100.0, 0.0];
pub const EXTENT_MM: [f64; 3] = [175.0, 200.0, 137.5];

impl Anatomy {
    pub fn of_subject(seed: u64, subject: u32) -> Anatomy {
        let mut r = Rng::new(mix(seed) ^ mix(0xa11_0000 + subject as u64));
        Anatomy {
            scale: r.range(0.88, 1.12),
            pitch: r.range(31.0, 37.0),
            lamina_depth: r.range(36.0, 48.0),
            sp_height: r.range(17.0, 24.0),
            lordosis: r.range(2.0, 8.0),
            spine_lordosis: r.range(-4.0, 4.0),
            fat: r.range(4.0, 14.0),
            skin_curvature: r.range(0.0015, 0.0035),
            spine_x: r.range(-6.0, 6.0),
            texture_seed: r.next_u64(),
        }
    }
}

impl SessionChange {
    pub fn of_session(seed: u64, subject: u32, session: u32) -> SessionChange {
        if session == 0 {
            return SessionChange { offset: [0.0; 2], yaw_deg: 0.0, deform_mm: 0.0, deform_phase: [0.0; 2], gain: 1.0 };
        }
        let mut r = Rng::new(mix(seed ^ 0x5e55) ^ mix(subject as u64) ^ mix(0xbeef_0000 + session as u64));
        SessionChange {
            offset: [r.range(-3.0, 3.0), r.range(-3.0, 3.0)],
            yaw_deg: r.range(-2.0, 2.0),
            deform_mm: r.range(0.5, 1.5),
            deform_phase: [r.range(0.0, std::f64::consts::TAU), r.range(0.0, std::f64::consts::TAU)],
            gain: r.range(0.88, 1.12),
        }
    }
}

/// Per-column anatomy, in tissue coordinates.
#[derive(Clone, Copy, Default)]
struct Column {
    u: f32,
    v: f32,
    dz: f32,
    skin: f32,
    fat_end: f32,
    bone: f32,
    bone_bright: f32,
    membrane: f32,
}

/// The geometry shared by generation and the ground truth.
struct Layout {
    a: Anatomy,
    s: SessionChange,
    centre: [f64; 2],
    target: u8,
}

impl Layout {
    fn yaw(&self) -> f64 {
        self.s.yaw_deg.to_radians()
    }
    /// World (x, y) mm → tissue (u, v) mm (u lateral from the spine, v cranial).
    fn to_tissue(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.centre[0] - self.s.offset[0], y - self.centre[1] - self.s.offset[1]);
        let (sn, cs) = self.yaw().sin_cos();
        (cs * dx + sn * dy - self.a.spine_x, -sn * dx + cs * dy)
    }
    fn tissue_to_world(&self, u: f64, v: f64) -> (f64, f64) {
        let u = u + self.a.spine_x;
        let (sn, cs) = self.yaw().sin_cos();
        (cs * u - sn * v + self.centre[0] + self.s.offset[0], sn * u + cs * v + self.centre[1] + self.s.offset[1])
    }
    fn deform(&self, u: f64, v: f64) -> f64 {
        let p = self.s.deform_phase;
        self.s.deform_mm * (u / 37.0 + p[0]).sin() * (v / 53.0 + p[1]).sin()
    }
    fn skin(&self, u: f64, v: f64) -> f64 {
        let z0 = EXTENT_MM[2] - 22.0;
        z0 + self.a.lordosis * (std::f64::consts::PI * v / 220.0).cos() - self.a.skin_curvature * u * u
            + 0.8 * (u / 23.0 + 1.0).sin() * (v / 31.0 + 2.0).sin()
    }
    /// Reference (lamina) height under the midline.
    fn zref(&self, v: f64) -> f64 {
        self.skin(0.0, v) - self.a.lamina_depth + self.a.spine_lordosis * (v / 90.0).sin()
    }
    /// Centre (v, mm) of vertebra i = 0 (L1) … 4 (L5); the L3–L4 interspace is at v = 0.
    fn vertebra(&self, i: usize) -> f64 {
        (2.0 - i as f64) * self.a.pitch - self.a.pitch / 2.0 + self.a.pitch
    }
    /// The target interspace centre (v) between L_k and L_{k+1}.
    fn interspace(&self) -> f64 {
        let k = self.target as f64;
        (3.0 - k) * self.a.pitch
    }

    /// Height of the topmost bone surface at (u, v), or −∞ where there is none.
    fn bone_top(&self, u: f64, v: f64) -> f64 {
        let s = self.a.scale;
        let au = u.abs();
        let ell = |t: f64| if t.abs() < 1.0 { (1.0 - t * t).sqrt() } else { -1.0 };
        let mut top = f64::NEG_INFINITY;
        for i in 0..5 {
            let vc = self.vertebra(i);
            let vl = v - vc;
            if vl.abs() > self.a.pitch * 1.2 {
                continue;
            }
            let zr = self.zref(vc);
            // Spinous process: a plate in the midline, tip rounded, projecting caudally.
            let pv = ell((vl + 5.0 * s) / (9.0 * s));
            let pu = ell(u / (3.5 * s));
            if pv > 0.0 && pu > 0.0 {
                top = top.max(zr + 6.0 + (self.a.sp_height * s - 6.0) * pv.powf(0.6) * pu.powf(0.35));
            }
            // Laminae: shingles sloping down cranially, a rounded caudal edge (the horse head).
            if (2.5 * s..17.0 * s).contains(&au) && (-9.0 * s..9.0 * s).contains(&vl) {
                let head = 2.5 * (-((vl + 6.5 * s) / (2.5 * s)).powi(2)).exp();
                let lat = ell((au - 9.75 * s) / (7.5 * s)).max(0.0).powf(0.3);
                top = top.max(zr + 1.0 - 0.55 * vl + head + 1.5 * lat);
            }
            // Articular processes: humps centred on the facet joints (camel humps).
            let pu = ell((au - 21.0 * s) / (6.0 * s));
            if pu > 0.0 {
                for vj in [vc - self.a.pitch / 2.0, vc + self.a.pitch / 2.0] {
                    let pv = ell((v - vj) / (0.5 * self.a.pitch));
                    if pv > 0.0 {
                        top = top.max(zr + 3.0 + 7.0 * s * pv.powf(0.8) * pu.powf(0.4));
                    }
                }
            }
            // Transverse processes: deeper fingers pointing laterally.
            let pv = ell((vl - 2.0 * s) / (4.0 * s));
            if pv > 0.0 && (20.0 * s..46.0 * s).contains(&au) {
                let tip = ell((au - 33.0 * s) / (13.0 * s)).max(0.0).powf(0.3);
                top = top.max(zr - 7.0 + 3.0 * pv * tip);
            }
            // Vertebral body: the posterior surface, deep.
            let pv = ell(vl / (13.0 * s));
            if pv > 0.0 && au < 18.0 * s {
                top = top.max(zr - 24.0 * s + 2.0 * pv);
            }
        }
        top
    }
}

fn check_target_level(spec: &PhantomSpec) -> Result<(), SimError> {
    if !(1..=4).contains(&spec.target_level) {
        return Err(SimError::Invalid(format!("target level {} must be 1 (L1–L2) … 4 (L4–L5)", spec.target_level)));
    }
    Ok(())
}

fn threads() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}

/// Grid of the volume for a size.
fn grid(size: PhantomSize) -> ([usize; 3], f64) {
    match size {
        PhantomSize::Full => ([350, 400, 275], 0.5),
        PhantomSize::Small => ([175, 200, 138], 1.0),
    }
}

impl Phantom {
    /// Generates the phantom (uses all cores; the result does not depend on their number).
    pub fn generate(spec: &PhantomSpec) -> Result<Phantom, SimError> {
        check_target_level(spec)?;
        if spec.model == PhantomModel::V2 {
            return Phantom::generate_v2(spec);
        }
        let anatomy = Anatomy::of_subject(spec.seed, spec.subject);
        let session = SessionChange::of_session(spec.seed, spec.subject, spec.session);
        let layout = Layout {
            a: anatomy,
            s: session,
            centre: [ORIGIN_MM[0] + EXTENT_MM[0] / 2.0, ORIGIN_MM[1] + EXTENT_MM[1] / 2.0],
            target: spec.target_level,
        };
        let (dims, sp) = grid(spec.size);
        let [nx, ny, nz] = dims;
        let columns = columns(&layout, nx, ny, sp);
        let mut data = vec![0u8; nx * ny * nz];
        let slab = nx * ny;
        let threads = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1).min(nz);
        let per = nz.div_ceil(threads);
        std::thread::scope(|scope| {
            for (t, chunk) in data.chunks_mut(slab * per).enumerate() {
                let (cols, layout) = (&columns, &layout);
                // The axial grain cannot be finer than the voxels.
                let axial = (0.8f32).max(sp as f32);
                scope.spawn(move || {
                    for (kk, plane) in chunk.chunks_mut(slab).enumerate() {
                        let k = t * per + kk;
                        let z = ORIGIN_MM[2] + k as f64 * sp;
                        for (out, col) in plane.iter_mut().zip(cols.iter()) {
                            *out = voxel(layout, col, z as f32, axial);
                        }
                    }
                });
            }
        });
        let volume = Volume::new(dims, [sp; 3], ORIGIN_MM, Voxels::U8(data))?;
        let skin = crate::skin::extract(&volume, SKIN_THRESHOLD, 0.002)?;
        let kin = ProbeKinematics::new(skin.clone());
        let s = anatomy.scale;
        let vt = layout.interspace();
        let pose = |u: f64, v: f64, transverse: bool| {
            let (x, y) = layout.tissue_to_world(u, v);
            let yaw = layout.yaw() + if transverse { -std::f64::consts::FRAC_PI_2 } else { 0.0 };
            kin.upright(x / 1000.0, y / 1000.0, yaw)
        };
        let views = [
            (StdView::Psl, pose(10.0 * s, vt, false)),
            (StdView::Psap, pose(21.0 * s, vt, false)),
            (StdView::Tsp, pose(0.0, layout.vertebra(spec.target_level as usize - 1) - 5.0 * s, true)),
        ];
        Ok(Phantom { spec: *spec, anatomy, session, volume, skin, views, body: None })
    }

    /// As [`Phantom::generate`], but a v2 volume comes from (or goes into) the cache in `dir`;
    /// v1 phantoms are generated (a second or two) and not cached.
    pub fn generate_cached(spec: &PhantomSpec, dir: &std::path::Path) -> Result<Phantom, SimError> {
        if spec.model == PhantomModel::V1 {
            return Phantom::generate(spec);
        }
        check_target_level(spec)?;
        let volume = crate::v2::cached_volume(spec, dir, threads())?;
        Phantom::v2_from(spec, crate::v2::Patient { body: crate::v2::body(spec), volume })
    }

    fn generate_v2(spec: &PhantomSpec) -> Result<Phantom, SimError> {
        Phantom::v2_from(spec, crate::v2::generate(spec, threads())?)
    }

    fn v2_from(spec: &PhantomSpec, p: crate::v2::Patient) -> Result<Phantom, SimError> {
        let skin = crate::skin::extract(&p.volume, SKIN_THRESHOLD, 0.002)?;
        let kin = ProbeKinematics::new(skin.clone());
        let views = StdView::ALL.map(|v| (v, crate::v2::view_pose(&p.body, &kin, v, spec.target_level, 1.0)));
        let b = &p.body;
        let l3 = &b.subject.levels[3];
        // v1's summary fields, for code that reads them (the pitch of the look-alike negatives).
        let anatomy = Anatomy {
            scale: b.subject.scale,
            pitch: b.subject.mean_pitch(),
            lamina_depth: b.subject.lamina_depth,
            sp_height: l3.sp_height,
            lordosis: b.subject.lordosis,
            spine_lordosis: 0.0,
            fat: b.subject.fat,
            skin_curvature: b.subject.skin_curvature,
            spine_x: b.subject.spine_x,
            texture_seed: b.subject.texture_seed,
        };
        let session = b.session;
        Ok(Phantom { spec: *spec, anatomy, session, volume: p.volume, skin, views, body: Some(Box::new(p.body)) })
    }

    pub fn view(&self, v: StdView) -> Pose {
        self.views.iter().find(|(k, _)| *k == v).expect("all three views").1
    }

    /// A displacement on the table (world x, y; any unit) in the anatomy's frame: (lateral,
    /// along the spine, cranial positive), the session's yaw taken out. v1 and v2 place the
    /// patient so: lateral = x and cranial = y before the session's yaw.
    pub fn to_anatomy(&self, dx: f64, dy: f64) -> (f64, f64) {
        let (sn, cs) = self.session.yaw_deg.to_radians().sin_cos();
        (cs * dx + sn * dy, -sn * dx + cs * dy)
    }

    /// The inverse of [`Phantom::to_anatomy`]: (lateral, along) → world (dx, dy).
    pub fn from_anatomy(&self, lateral: f64, along: f64) -> (f64, f64) {
        let (sn, cs) = self.session.yaw_deg.to_radians().sin_cos();
        (cs * lateral - sn * along, sn * lateral + cs * along)
    }

    /// The reference images of the three views.
    pub fn reference_images(&self, slicer: &Slicer, params: &ImagingParams) -> [(StdView, Vec<u8>); 3] {
        self.views.map(|(v, p)| (v, slicer.slice(&p, params)))
    }
}

/// Speckle amplitude: the multiplicative factor spans 1 ± contrast/2.
const SPECKLE_CONTRAST: f32 = 0.6;
/// Speckle grain length across the beam (lateral and elevational resolution), mm.
const SPECKLE_LATERAL_MM: f32 = 6.0;
const FIBRE_MM: f32 = 5.0;

/// Thickness of a bone surface echo, mm.
const ECHO_MM: f32 = 1.8;

/// The skin threshold used for phantoms (0–255).
pub const SKIN_THRESHOLD: f64 = sononav_volume::skin::DEFAULT_THRESHOLD;

fn columns(l: &Layout, nx: usize, ny: usize, sp: f64) -> Vec<Column> {
    let mut cols = vec![Column::default(); nx * ny];
    for j in 0..ny {
        for i in 0..nx {
            let (x, y) = (ORIGIN_MM[0] + i as f64 * sp, ORIGIN_MM[1] + j as f64 * sp);
            let (u, v) = l.to_tissue(x, y);
            let skin = l.skin(u, v);
            let bone = l.bone_top(u, v);
            cols[i + nx * j] = Column {
                u: u as f32,
                v: v as f32,
                dz: l.deform(u, v) as f32,
                skin: skin as f32,
                fat_end: (skin - 1.8 - l.a.fat * (1.0 - 0.004 * u * u).max(0.3)) as f32,
                bone: bone as f32,
                bone_bright: 1.0,
                membrane: (l.zref(v) - 4.0) as f32,
            };
        }
    }
    // Surface brightness ∝ how squarely the bone faces the probe (|n_z| of its top surface).
    let h = 0.5f64;
    for j in 0..ny {
        for i in 0..nx {
            let c = cols[i + nx * j];
            if !c.bone.is_finite() {
                continue;
            }
            let (u, v) = (c.u as f64, c.v as f64);
            let b = c.bone as f64;
            let g = |du: f64, dv: f64| {
                let t = l.bone_top(u + du, v + dv);
                if t.is_finite() { (t - b).clamp(-3.0 * h, 3.0 * h) } else { -3.0 * h }
            };
            let gu = (g(h, 0.0) - g(-h, 0.0)) / (2.0 * h);
            let gv = (g(0.0, h) - g(0.0, -h)) / (2.0 * h);
            cols[i + nx * j].bone_bright = (1.0 / (1.0 + gu * gu + gv * gv).sqrt()) as f32;
        }
    }
    cols
}

/// Intensity of the voxel at world height z (mm) in column `c`.
fn voxel(l: &Layout, c: &Column, z: f32, axial: f32) -> u8 {
    let zt = z - c.dz;
    let depth = c.skin - zt;
    if depth < 0.0 {
        return 0; // gel
    }
    let seed = l.a.texture_seed;
    let (u, v) = (c.u, c.v);
    // Speckle: fine, laterally elongated grain fixed to the tissue.
    let speckle = value3(seed, u / SPECKLE_LATERAL_MM, v / SPECKLE_LATERAL_MM, zt / axial);
    let sp = 1.0 + SPECKLE_CONTRAST * (speckle - 0.5);
    let atten = (-0.009 * depth).exp();
    let gain = l.s.gain as f32;
    let val = if zt <= c.bone {
        let below = c.bone - zt;
        if below < ECHO_MM {
            // Bone surface echo (the brightest reflector), fading into the bone.
            let fade = 1.0 - 0.6 * below / ECHO_MM;
            (170.0 + 130.0 * c.bone_bright) * fade * (0.85 + 0.3 * speckle) + 8.0 * sp
        } else {
            // Acoustic shadow: nearly anechoic.
            3.0 * sp * (-(below - ECHO_MM) / 6.0).exp()
        }
    } else if depth < 1.8 {
        165.0 * sp
    } else if zt > c.fat_end {
        // Fat: hypoechoic with bright septa.
        let septa = value3(seed ^ 0x5e97a, u / 6.0, v / 9.0, zt / 0.8);
        let s = if (septa - 0.5).abs() < 0.04 { 2.2 } else { 1.0 };
        50.0 * sp * s
    } else if zt > c.fat_end - 1.0 {
        150.0 * sp // superficial fascia
    } else {
        // Muscle: fibres run cranio-caudally (long in v), with fascial planes.
        let fib = value3(seed ^ 0xf1b3, u / FIBRE_MM, v / 12.0, zt / 0.9);
        let coarse = value3(seed ^ 0xc0a5, u / 9.0, v / 12.0, zt / 7.0);
        let membrane = if (zt - c.membrane).abs() < 0.7 && u.abs() < 14.0 { 1.8 } else { 1.0 };
        let fascia = if ((c.fat_end - zt) - 14.0).abs() < 0.6 { 1.7 } else { 1.0 };
        (70.0 + 45.0 * fib) * (0.8 + 0.4 * coarse) * sp * membrane * fascia
    };
    (val * atten * gain).round().clamp(1.0, 255.0) as u8
}

/// The previews and ground truth written next to a phantom volume.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ViewsFile {
    pub seed: u64,
    pub subject: u32,
    pub session: u32,
    pub size: PhantomSize,
    pub target_level: String,
    #[serde(default, skip_serializing_if = "is_v1")]
    pub model: PhantomModel,
    /// The volume file these poses belong to.
    pub volume: String,
    /// world_from_probe per view: position (m), orientation quaternion (x, y, z, w).
    pub views: std::collections::BTreeMap<StdView, PoseEntry>,
    pub imaging: ImagingParams,
    pub anatomy: Anatomy,
    pub session_change: SessionChange,
}

impl Phantom {
    pub fn views_file(&self, volume_name: &str, imaging: &ImagingParams) -> ViewsFile {
        let lv = self.spec.target_level;
        ViewsFile {
            seed: self.spec.seed,
            subject: self.spec.subject,
            session: self.spec.session,
            size: self.spec.size,
            target_level: format!("L{}-L{}", lv, lv + 1),
            model: self.spec.model,
            volume: volume_name.to_string(),
            views: self.views.iter().map(|(v, p)| (*v, PoseEntry::from_pose(p))).collect(),
            imaging: *imaging,
            anatomy: self.anatomy,
            session_change: self.session,
        }
    }
}

/// A pose near `pose` on the skin: translated by `d_m` in a random world-horizontal direction
/// and rotated by `theta_rad` about a random axis, re-placed on the skin (tilt-limited by
/// retrying the axis). Used for the navigation-difficulty curves.
pub fn perturb(kin: &ProbeKinematics, pose: &Pose, d_m: f64, theta_rad: f64, rng: &mut Rng) -> Pose {
    let phi = rng.range(0.0, std::f64::consts::TAU);
    let t = [pose.translation[0] + d_m * phi.cos(), pose.translation[1] + d_m * phi.sin(), 0.0];
    for _ in 0..100 {
        let axis = crate::geom::normalize([rng.normal(), rng.normal(), rng.normal()]);
        let r = Mat3::from_axis_angle(axis, theta_rad).mul(&pose.rotation);
        let p = kin.on_skin(&Pose::new(r, t));
        if p.tilt() <= kin.max_tilt_rad {
            return p;
        }
    }
    // Fall back to a rotation about the vertical, which keeps the tilt.
    let r = Mat3::from_axis_angle([0.0, 0.0, 1.0], theta_rad).mul(&pose.rotation);
    kin.on_skin(&Pose::new(r, t))
}

/// SSIM against a view's reference image of images taken near it and far from it.
#[derive(Debug, Clone, Serialize)]
pub struct Difficulty {
    pub view: StdView,
    /// d ≤ 5 mm and θ ≤ 5° (uniform in each).
    pub near: Vec<f64>,
    /// d > 20 mm or θ > 20° (half each: d ∈ (20, 40] mm with θ ≤ 20°, or θ ∈ (20, 40]° with d ≤ 20 mm).
    pub far: Vec<f64>,
}

pub fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    if s.is_empty() { f64::NAN } else { s[s.len() / 2] }
}

impl Difficulty {
    pub fn near_median(&self) -> f64 {
        median(&self.near)
    }
    pub fn far_median(&self) -> f64 {
        median(&self.far)
    }
}

/// The navigation-difficulty curves of a phantom: `samples` poses near and far per view.
pub fn difficulty(ph: &Phantom, slicer: &Slicer, params: &ImagingParams, samples: usize, seed: u64) -> Vec<Difficulty> {
    let kin = ProbeKinematics::new(ph.skin.clone());
    let mut rng = Rng::new(seed);
    let (w, h) = (params.width, params.height);
    let mut out = vec![];
    for (view, gt) in ph.views {
        let reference = slicer.slice(&gt, params);
        let mut near = vec![];
        let mut far = vec![];
        for n in 0..samples {
            let p = perturb(&kin, &gt, rng.range(0.0, 0.005), rng.range(0.0, 5f64.to_radians()), &mut rng);
            near.push(crate::ssim::ssim(&reference, &slicer.slice(&p, params), w, h));
            let (d, t) = if n % 2 == 0 {
                (rng.range(0.020, 0.040), rng.range(0.0, 20f64.to_radians()))
            } else {
                (rng.range(0.0, 0.020), rng.range(20f64.to_radians(), 40f64.to_radians()))
            };
            let p = perturb(&kin, &gt, d, t, &mut rng);
            far.push(crate::ssim::ssim(&reference, &slicer.slice(&p, params), w, h));
        }
        out.push(Difficulty { view, near, far });
    }
    out
}

/// The look-alikes of each view at the patient's target level (v2 patients only).
pub fn look_alikes(
    ph: &Phantom,
    slicer: &crate::Slicer,
    params: &crate::ImagingParams,
) -> Result<Vec<crate::v2::LookAlikes>, SimError> {
    let body = ph.body.as_deref().ok_or(SimError::NeedsV2("look-alikes"))?;
    let kin = crate::ProbeKinematics::new(ph.skin.clone());
    let k = ph.spec.target_level;
    let (w, h) = (params.width, params.height);
    let img = |v, level, side| slicer.slice(&crate::v2::view_pose(body, &kin, v, level, side), params);
    Ok(StdView::ALL
        .iter()
        .map(|&v| {
            let r = img(v, k, 1.0);
            let s = |o: &[u8]| crate::ssim::ssim(&r, o, w, h);
            crate::v2::LookAlikes {
                view: v,
                up: s(&img(v, k - 1, 1.0)),
                down: s(&img(v, k + 1, 1.0)),
                mirror: (v != StdView::Tsp).then(|| s(&img(v, k, -1.0))),
            }
        })
        .collect())
}
