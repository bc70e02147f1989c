//! The labelled dataset of DESIGN.md §7 (paper IV-A), over virtual patients.
//!
//! Candidate poses: probe upright on the skin at positions on a `grid_px` grid (pixels of the
//! imaging model, 10 px = 5 mm) within the central `central_fraction` of the volume in x and
//! y; yaw every `fine_step_deg` within ±`fine_range_deg` of each view's yaw and every
//! `coarse_step_deg` elsewhere. Labels: a view when within `view_mm` / `view_deg` of its pose
//! and the SSIM with its reference image exceeds `ssim_min` (the nearest such view when
//! several qualify); background when more than `background_mm` or `background_deg` away from
//! every view; otherwise dropped.

use crate::Class;
use scan_model::StdView;
use serde::{Deserialize, Serialize};
use sim_probe::geom::Pose;
use sim_probe::phantom::Phantom;
use sim_probe::{ImagingParams, ProbeKinematics, Slicer};

/// The sampling and labelling protocol (defaults = the paper's).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Protocol {
    pub grid_px: usize,
    pub central_fraction: f64,
    pub fine_step_deg: f64,
    pub fine_range_deg: f64,
    pub coarse_step_deg: f64,
    pub view_mm: f64,
    pub view_deg: f64,
    pub ssim_min: f64,
    pub background_mm: f64,
    pub background_deg: f64,
    /// Hard negatives beyond the paper: per volume, `hard_negatives` jittered copies of each
    /// view moved one vertebral pitch up and down the spine and, for PSL and PSAP, to the other
    /// side's site ([`look_alike_poses`]), added as background (where the protocol labels
    /// them so). 0 = none (the paper).
    #[serde(skip_serializing_if = "is_zero")]
    pub hard_negatives: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

impl Default for Protocol {
    fn default() -> Self {
        Protocol {
            grid_px: 10,
            central_fraction: 0.4,
            fine_step_deg: 2.0,
            fine_range_deg: 10.0,
            coarse_step_deg: 30.0,
            view_mm: 10.0,
            view_deg: 10.0,
            ssim_min: 0.5,
            background_mm: 20.0,
            background_deg: 20.0,
            hard_negatives: 0,
        }
    }
}

impl Protocol {
    pub fn validate(&self) -> Result<(), crate::Error> {
        let pos = |v: f64, n: &str| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(crate::Error::Config(format!("{n} must be > 0, got {v}")))
            }
        };
        if self.grid_px == 0 {
            return Err(crate::Error::Config("grid_px must be ≥ 1".into()));
        }
        if !(self.central_fraction > 0.0 && self.central_fraction <= 1.0) {
            return Err(crate::Error::Config(format!("central_fraction {} must be in (0, 1]", self.central_fraction)));
        }
        pos(self.fine_step_deg, "fine_step_deg")?;
        pos(self.coarse_step_deg, "coarse_step_deg")?;
        pos(self.view_mm, "view_mm")?;
        pos(self.view_deg, "view_deg")?;
        if self.background_mm < self.view_mm || self.background_deg < self.view_deg {
            return Err(crate::Error::Config("the background thresholds must not be below the view thresholds".into()));
        }
        Ok(())
    }

    /// The label of an image taken at `pose`, or None (dropped). `ssim_with(v)` is the SSIM
    /// between the image and view v's reference; it is only asked for views within reach.
    pub fn label(
        &self,
        pose: &Pose,
        views: &[(StdView, Pose)],
        mut ssim_with: impl FnMut(StdView) -> f64,
    ) -> Option<Class> {
        let mut best: Option<(f64, StdView)> = None;
        let mut all_far = true;
        for &(v, goal) in views {
            let (d, t) = pose.distance(&goal);
            let (d_mm, t_deg) = (d * 1000.0, t.to_degrees());
            if d_mm <= self.background_mm && t_deg <= self.background_deg {
                all_far = false;
            }
            if d_mm <= self.view_mm && t_deg <= self.view_deg && ssim_with(v) > self.ssim_min {
                let score = d_mm / self.view_mm + t_deg / self.view_deg;
                if best.is_none_or(|(s, _)| score < s) {
                    best = Some((score, v));
                }
            }
        }
        match best {
            Some((_, v)) => Some(Class::from(v)),
            None if all_far => Some(Class::Background),
            None => None,
        }
    }

    /// The candidate yaws (radians): fine around each view's yaw, coarse elsewhere.
    pub fn yaws(&self, view_yaws: &[f64]) -> Vec<f64> {
        let mut out: Vec<f64> = vec![];
        let n = (self.fine_range_deg / self.fine_step_deg).floor() as i64;
        for &y in view_yaws {
            for k in -n..=n {
                let a = wrap(y + (k as f64 * self.fine_step_deg).to_radians());
                if !out.iter().any(|&b| angle_gap(a, b) < 1e-6) {
                    out.push(a);
                }
            }
        }
        let fine = out.clone();
        let coarse = (360.0 / self.coarse_step_deg).round() as usize;
        for k in 0..coarse {
            let a = wrap((k as f64 * self.coarse_step_deg).to_radians());
            // "Elsewhere": coarse yaws inside a fine window are already covered by it.
            if view_yaws.iter().all(|&y| angle_gap(a, y) > self.fine_range_deg.to_radians() + 1e-9)
                && !fine.iter().any(|&b| angle_gap(a, b) < 1e-6)
            {
                out.push(a);
            }
        }
        out
    }

    /// The candidate poses on a phantom.
    pub fn candidates(&self, ph: &Phantom, imaging: &ImagingParams) -> Vec<Pose> {
        let kin = ProbeKinematics::new(ph.skin.clone());
        let (bx, by) = ph.skin.bounds();
        let step = self.grid_px as f64 * imaging.pixel_m;
        let axis = |b: [f64; 2]| {
            let (len, mid) = (b[1] - b[0], (b[0] + b[1]) / 2.0);
            let half = self.central_fraction * len / 2.0;
            let n = (half / step).floor() as i64;
            (-n..=n).map(move |k| mid + k as f64 * step)
        };
        let view_yaws: Vec<f64> = {
            let mut y: Vec<f64> = vec![];
            for (_, p) in &ph.views {
                let a = yaw_of(p);
                if !y.iter().any(|&b| angle_gap(a, b) < 1e-3) {
                    y.push(a);
                }
            }
            y
        };
        let yaws = self.yaws(&view_yaws);
        let mut out = vec![];
        for x in axis(bx) {
            for y in axis(by) {
                for &a in &yaws {
                    out.push(kin.upright(x, y, a));
                }
            }
        }
        out
    }
}

/// Yaw of a probe pose: the angle of its array (+y) from world +y about world z.
pub fn yaw_of(p: &Pose) -> f64 {
    let y = p.rotation.col(1);
    (-y[0]).atan2(y[1])
}

fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    a.rem_euclid(t)
}

fn angle_gap(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::TAU);
    d.min(std::f64::consts::TAU - d)
}

/// Background samples kept per volume (of ~8 000 candidates), for training and test sets alike:
/// about three per view sample.
pub const BACKGROUND_CAP: usize = 400;

/// Labelled images of one or more volumes, `size × size` mono8 each.
#[derive(Debug, Clone, Default)]
pub struct Dataset {
    pub size: usize,
    pub images: Vec<u8>,
    pub labels: Vec<Class>,
    /// Index of the volume each sample came from.
    pub volume: Vec<u16>,
}

impl Dataset {
    pub fn len(&self) -> usize {
        self.labels.len()
    }
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }
    pub fn image(&self, i: usize) -> &[u8] {
        let n = self.size * self.size;
        &self.images[i * n..(i + 1) * n]
    }
    pub fn counts(&self) -> [usize; 4] {
        let mut c = [0; 4];
        for l in &self.labels {
            c[*l as usize] += 1;
        }
        c
    }
    pub fn push(&mut self, img: &[u8], label: Class, volume: u16) {
        self.images.extend_from_slice(img);
        self.labels.push(label);
        self.volume.push(volume);
    }
    pub fn append(&mut self, other: Dataset) {
        assert!(self.is_empty() || self.size == other.size, "datasets of different image sizes");
        self.size = other.size;
        self.images.extend(other.images);
        self.labels.extend(other.labels);
        self.volume.extend(other.volume);
    }

    /// The samples whose volume index passes `keep`, in order.
    pub fn select(&self, keep: impl Fn(u16) -> bool) -> Dataset {
        let mut out = Dataset { size: self.size, ..Default::default() };
        for i in (0..self.len()).filter(|&i| keep(self.volume[i])) {
            out.push(self.image(i), self.labels[i], self.volume[i]);
        }
        out
    }

    /// Writes the dataset (a small binary file: magic, size, count, labels, volumes, images).
    pub fn save(&self, path: &std::path::Path) -> std::io::Result<()> {
        let mut b = Vec::with_capacity(self.images.len() + 3 * self.len() + 24);
        b.extend_from_slice(b"SNVDS001");
        b.extend_from_slice(&(self.size as u64).to_le_bytes());
        b.extend_from_slice(&(self.len() as u64).to_le_bytes());
        b.extend(self.labels.iter().map(|l| *l as u8));
        for v in &self.volume {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&self.images);
        std::fs::write(path, b)
    }

    pub fn load(path: &std::path::Path) -> Result<Dataset, crate::Error> {
        let b = std::fs::read(path).map_err(crate::Error::io(path))?;
        let bad = |why: &str| crate::Error::file(path)(format!("not a sononav dataset file ({why})"));
        if b.len() < 24 || &b[..8] != b"SNVDS001" {
            return Err(bad("bad magic"));
        }
        let size = u64::from_le_bytes(b[8..16].try_into().expect("8 bytes")) as usize;
        let n = u64::from_le_bytes(b[16..24].try_into().expect("8 bytes")) as usize;
        let want = size.checked_mul(size).and_then(|p| p.checked_mul(n)).and_then(|p| p.checked_add(24 + 3 * n));
        if want != Some(b.len()) {
            return Err(bad("truncated or wrong length"));
        }
        let labels = b[24..24 + n]
            .iter()
            .map(|&l| Class::from_index(l as usize).ok_or_else(|| bad("bad label")))
            .collect::<Result<Vec<_>, _>>()?;
        let volume = b[24 + n..24 + 3 * n].chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect();
        Ok(Dataset { size, images: b[24 + 3 * n..].to_vec(), labels, volume })
    }
}

/// Where a look-alike pose comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LookAlike {
    /// One vertebral pitch cranial (+1) or caudal (−1) of the view.
    Level(i8),
    /// PSL or PSAP mirrored across the midline (the TSP line): the other side's site.
    Mirror,
}

/// Poses that look like a view but are not (upright on the skin): each view moved one
/// vertebral pitch up and down the spine in the anatomy's frame and, for PSL and PSAP,
/// mirrored across the midline; `n` copies of each, the first exact and the others jittered
/// by up to ±2 mm and ±4° of yaw (seeded).
pub fn look_alike_poses(ph: &Phantom, n: usize, seed: u64) -> Vec<(StdView, LookAlike, Pose)> {
    let kin = ProbeKinematics::new(ph.skin.clone());
    let tsp = ph.view(StdView::Tsp).translation;
    let mut rng = scan_model::Rng::new(seed ^ 0x100c_a11e);
    let mut out = vec![];
    for &(v, goal) in &ph.views {
        // Lateral offset of the view from the midline (mm).
        let g = ph.to_anatomy((goal.translation[0] - tsp[0]) * 1000.0, (goal.translation[1] - tsp[1]) * 1000.0).0;
        let mut kinds =
            vec![(LookAlike::Level(1), 0.0, ph.anatomy.pitch), (LookAlike::Level(-1), 0.0, -ph.anatomy.pitch)];
        if v != StdView::Tsp {
            kinds.push((LookAlike::Mirror, -2.0 * g, 0.0));
        }
        for (kind, lat, along) in kinds {
            for k in 0..n {
                let (jl, ja, jy) = if k == 0 {
                    (0.0, 0.0, 0.0)
                } else {
                    (rng.range(-2.0, 2.0), rng.range(-2.0, 2.0), rng.range(-4.0, 4.0))
                };
                let (dx, dy) = ph.from_anatomy(lat + jl, along + ja);
                let mut q = goal;
                q.translation[0] += dx / 1000.0;
                q.translation[1] += dy / 1000.0;
                q.rotation = sim_probe::Mat3::from_axis_angle([0.0, 0.0, 1.0], jy.to_radians()).mul(&q.rotation);
                out.push((v, kind, kin.on_skin(&q)));
            }
        }
    }
    out
}

/// How many background samples to keep per volume (None = all), chosen by a seeded shuffle.
pub fn build_volume(
    ph: &Phantom,
    protocol: &Protocol,
    imaging: &ImagingParams,
    background_cap: Option<usize>,
    volume_index: u16,
    seed: u64,
) -> Dataset {
    build_volume_posed(ph, protocol, imaging, background_cap, volume_index, seed).0
}

/// [`build_volume`] and the probe pose (world_from_probe) of each sample, in order.
pub fn build_volume_posed(
    ph: &Phantom,
    protocol: &Protocol,
    imaging: &ImagingParams,
    background_cap: Option<usize>,
    volume_index: u16,
    seed: u64,
) -> (Dataset, Vec<Pose>) {
    assert_eq!(imaging.width, imaging.height, "square images");
    let mut posed = vec![];
    let slicer = Slicer::new(&ph.volume);
    let refs = ph.reference_images(&slicer, imaging);
    let (w, h) = (imaging.width, imaging.height);
    let mut ds = Dataset { size: w, ..Default::default() };
    let mut backgrounds: Vec<Pose> = vec![];
    let mut img = vec![0u8; w * h];
    for pose in protocol.candidates(ph, imaging) {
        let mut sliced = false;
        let label = protocol.label(&pose, &ph.views, |v| {
            if !sliced {
                slicer.slice_into(&pose, imaging, &mut img);
                sliced = true;
            }
            let r = &refs.iter().find(|(k, _)| *k == v).expect("all views").1;
            sim_probe::ssim::ssim(r, &img, w, h)
        });
        match label {
            Some(Class::Background) => backgrounds.push(pose),
            Some(c) => {
                ds.push(&img, c, volume_index);
                posed.push(pose);
            }
            None => {}
        }
    }
    // Seeded Fisher–Yates, then keep the first `cap`.
    let mut rng = scan_model::Rng::new(seed ^ (volume_index as u64) << 32);
    for i in (1..backgrounds.len()).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        backgrounds.swap(i, j);
    }
    backgrounds.truncate(background_cap.unwrap_or(usize::MAX));
    for p in backgrounds {
        slicer.slice_into(&p, imaging, &mut img);
        ds.push(&img, Class::Background, volume_index);
        posed.push(p);
    }
    for (_, _, p) in look_alike_poses(ph, protocol.hard_negatives, seed ^ volume_index as u64) {
        // Only where the protocol calls it background (far from every view).
        if protocol.label(&p, &ph.views, |_| 1.0) == Some(Class::Background) {
            slicer.slice_into(&p, imaging, &mut img);
            ds.push(&img, Class::Background, volume_index);
            posed.push(p);
        }
    }
    debug_assert_eq!(posed.len(), ds.len());
    (ds, posed)
}

/// Which virtual patients a split's dataset is built from: the phantom model and, for v2,
/// where its volumes are cached ([`Phantom::generate_cached`]).
#[derive(Debug, Clone)]
pub struct Patients {
    pub model: sim_probe::PhantomModel,
    pub cache: std::path::PathBuf,
}

impl Default for Patients {
    fn default() -> Self {
        Patients { model: sim_probe::PhantomModel::V2, cache: "data/cache".into() }
    }
}

/// Builds the dataset of a benchmark split, volume by volume (`progress(done, total)` after each).
#[allow(clippy::too_many_arguments)]
pub fn build_split(
    split: sim_probe::benchmark::Split,
    seed: u64,
    size: sim_probe::PhantomSize,
    patients: &Patients,
    protocol: &Protocol,
    imaging: &ImagingParams,
    background_cap: Option<usize>,
    progress: impl FnMut(usize, usize),
) -> Result<Dataset, crate::Error> {
    let specs = sim_probe::benchmark::volumes_of(patients.model, split, seed, size);
    build_volumes(&specs, 0, seed, patients, protocol, imaging, background_cap, progress)
}

/// Builds the dataset of the given volumes; their samples get the volume indices
/// `first_index`, `first_index + 1`, … (the index also seeds each volume's look-alike poses).
#[allow(clippy::too_many_arguments)]
pub fn build_volumes(
    specs: &[sim_probe::PhantomSpec],
    first_index: u16,
    seed: u64,
    patients: &Patients,
    protocol: &Protocol,
    imaging: &ImagingParams,
    background_cap: Option<usize>,
    mut progress: impl FnMut(usize, usize),
) -> Result<Dataset, crate::Error> {
    protocol.validate()?;
    imaging.validate()?;
    if first_index as usize + specs.len() > u16::MAX as usize + 1 {
        return Err(crate::Error::Config(format!(
            "{} volumes from index {first_index}: more than u16 holds",
            specs.len()
        )));
    }
    let mut ds = Dataset { size: imaging.width, ..Default::default() };
    for (i, spec) in specs.iter().enumerate() {
        let ph = Phantom::generate_cached(spec, &patients.cache)?;
        ds.append(build_volume(&ph, protocol, imaging, background_cap, first_index + i as u16, seed));
        progress(i + 1, specs.len());
    }
    Ok(ds)
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim_probe::geom::Mat3;

    #[test]
    fn select_keeps_the_chosen_volumes_images_labels_and_order() {
        let mut ds = Dataset { size: 2, ..Default::default() };
        for k in 0..6u8 {
            ds.push(&[k; 4], Class::from_index(k as usize % 4).expect("class"), (k % 3) as u16);
        }
        let odd = ds.select(|v| v == 1);
        assert_eq!(odd.volume, vec![1, 1]);
        assert_eq!(odd.labels, vec![Class::Psap, Class::Psl]);
        assert_eq!(odd.images, vec![1, 1, 1, 1, 4, 4, 4, 4]);
        let rest = ds.select(|v| v != 1);
        assert_eq!(rest.len() + odd.len(), ds.len());
        assert!(ds.select(|_| false).is_empty());
    }

    /// An upright probe at (x, y) mm with yaw `deg`.
    fn at(x_mm: f64, y_mm: f64, deg: f64) -> Pose {
        let r = Mat3::from_axis_angle([0.0, 0.0, 1.0], deg.to_radians());
        let down = Mat3::from_columns([-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]);
        Pose::new(r.mul(&down), [x_mm / 1000.0, y_mm / 1000.0, 0.1])
    }

    fn views() -> Vec<(StdView, Pose)> {
        vec![
            (StdView::Psl, at(0.0, 0.0, 0.0)),
            (StdView::Psap, at(11.0, 0.0, 0.0)),
            (StdView::Tsp, at(0.0, 30.0, 90.0)),
        ]
    }

    #[test]
    fn labels_follow_the_protocol_on_constructed_poses() {
        let p = Protocol::default();
        let v = views();
        let good = |_| 0.8;
        // Inside 10 mm / 10° with SSIM > 0.5: the view.
        assert_eq!(p.label(&at(-6.0, 0.0, 0.0), &v, good), Some(Class::Psl));
        assert_eq!(p.label(&at(0.0, 30.0, 98.0), &v, good), Some(Class::Tsp));
        assert_eq!(p.label(&at(0.0, 37.0, 84.0), &v, good), Some(Class::Tsp));
        // Same position, SSIM too low: not a view, and too close to be background.
        assert_eq!(p.label(&at(-6.0, 0.0, 0.0), &v, |_| 0.5), None);
        // Within reach of PSL and PSAP: the nearer one.
        assert_eq!(p.label(&at(4.0, 0.0, 0.0), &v, good), Some(Class::Psl));
        assert_eq!(p.label(&at(7.0, 0.0, 0.0), &v, good), Some(Class::Psap));
        // PSL reachable, PSAP not good enough: PSL even though PSAP is nearer.
        assert_eq!(p.label(&at(7.0, 0.0, 0.0), &v, |w| if w == StdView::Psl { 0.6 } else { 0.2 }), Some(Class::Psl));
        // Between 10 and 20 (mm or degrees): dropped.
        assert_eq!(p.label(&at(-15.0, 0.0, 0.0), &v, good), None);
        assert_eq!(p.label(&at(0.0, 0.0, 15.0), &v, good), None);
        assert_eq!(p.label(&at(0.0, 0.0, 10.5), &v, good), None);
        // Beyond 20 mm or 20° from every view: background, whatever the SSIM.
        assert_eq!(p.label(&at(-21.0, 0.0, 0.0), &v, good), Some(Class::Background));
        assert_eq!(p.label(&at(0.0, 0.0, 25.0), &v, good), Some(Class::Background));
        assert_eq!(p.label(&at(0.0, 0.0, 180.0), &v, good), Some(Class::Background));
        // Position inside, yaw 21° off: background (more than 20° from every view).
        assert_eq!(p.label(&at(5.0, 0.0, 21.0), &v, good), Some(Class::Background));
    }

    #[test]
    fn ssim_is_only_asked_for_views_within_reach() {
        let p = Protocol::default();
        let mut asked = vec![];
        p.label(&at(4.0, 0.0, 2.0), &views(), |v| {
            asked.push(v);
            0.9
        });
        assert_eq!(asked, [StdView::Psl, StdView::Psap]);
    }

    #[test]
    fn yaws_are_fine_near_the_views_and_coarse_elsewhere() {
        let p = Protocol::default();
        let y = p.yaws(&[0.0, std::f64::consts::FRAC_PI_2]);
        // 11 fine around each of the two view yaws, then the 30° multiples outside ±10°:
        // 0° and 90° fall inside a fine window, leaving 10 coarse.
        assert_eq!(y.len(), 22 + 10);
        let deg: Vec<f64> = y.iter().map(|a| a.to_degrees()).collect();
        assert!(deg.iter().any(|d| (d - 352.0).abs() < 1e-9) && deg.iter().any(|d| (d - 98.0).abs() < 1e-9));
        assert!(deg.iter().any(|d| (d - 120.0).abs() < 1e-9));
        assert!(!deg.iter().any(|d| (d - 30.0).abs() > 1e-9 && (d - 30.0).abs() < 1.0));
    }

    #[test]
    fn dataset_file_round_trip_and_bad_files() {
        let mut ds = Dataset { size: 3, ..Default::default() };
        ds.push(&[1, 2, 3, 4, 5, 6, 7, 8, 9], Class::Tsp, 4);
        ds.push(&[9; 9], Class::Background, 300);
        let dir = std::env::temp_dir().join(format!("vr_ds_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("d.bin");
        ds.save(&f).unwrap();
        let back = Dataset::load(&f).unwrap();
        assert_eq!((back.size, &back.images, &back.labels, &back.volume), (3, &ds.images, &ds.labels, &ds.volume));
        let bytes = std::fs::read(&f).unwrap();
        std::fs::write(&f, &bytes[..bytes.len() - 1]).unwrap();
        assert!(Dataset::load(&f).unwrap_err().to_string().contains("truncated"));
        std::fs::write(&f, b"not a dataset at all").unwrap();
        assert!(Dataset::load(&f).unwrap_err().to_string().contains("magic"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_small_phantom_gives_views_of_all_three_kinds_and_backgrounds() {
        let ph =
            Phantom::generate(&sim_probe::PhantomSpec { size: sim_probe::PhantomSize::Small, ..Default::default() })
                .unwrap();
        let imaging = ImagingParams::default();
        let p = Protocol::default();
        let cands = p.candidates(&ph, &imaging);
        let yaws = p.yaws(&[yaw_of(&ph.views[0].1), yaw_of(&ph.views[2].1)]).len();
        // Positions: a 5 mm grid centred on the volume, spanning its central 40 % (less < 5 mm).
        let (bx, by) = ph.skin.bounds();
        for (axis, b) in [(0, bx), (1, by)] {
            let mut v: Vec<f64> = cands.iter().map(|c| c.translation[axis]).collect();
            v.sort_by(f64::total_cmp);
            v.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
            assert!(v.windows(2).all(|w| (w[1] - w[0] - 0.005).abs() < 1e-9), "5 mm grid");
            let (span, len) = (v[v.len() - 1] - v[0], b[1] - b[0]);
            assert!(span <= 0.4 * len + 1e-9 && span > 0.4 * len - 0.010, "span {span} of {len}");
            assert!(((v[0] + v[v.len() - 1]) / 2.0 - (b[0] + b[1]) / 2.0).abs() < 1e-9, "centred");
        }
        assert_eq!(cands.len() % yaws, 0);
        let ds = build_volume(&ph, &p, &imaging, Some(50), 0, 1);
        let c = ds.counts();
        assert!(c[0] > 0 && c[1] > 0 && c[2] > 0, "{c:?}");
        assert_eq!(c[3], 50);
        let again = build_volume(&ph, &p, &imaging, Some(50), 0, 1);
        assert_eq!(again.images, ds.images, "deterministic");
    }

    #[test]
    fn further_volumes_are_numbered_from_their_first_index_and_built_as_alone() {
        let specs: Vec<_> = [2000, 2001]
            .map(|subject| sim_probe::PhantomSpec {
                size: sim_probe::PhantomSize::Small,
                subject,
                ..Default::default()
            })
            .to_vec();
        let dir = std::env::temp_dir().join(format!("sononav_build_volumes_{}", std::process::id()));
        let patients = Patients { model: sim_probe::PhantomModel::V1, cache: dir.clone() };
        let (p, imaging) = (Protocol::default(), ImagingParams::default());
        let mut seen = vec![];
        let ds = build_volumes(&specs, 25, 1, &patients, &p, &imaging, Some(10), |d, n| seen.push((d, n))).unwrap();
        assert_eq!(seen, vec![(1, 2), (2, 2)]);
        let mut alone = Dataset::default();
        for (i, s) in specs.iter().enumerate() {
            alone.append(build_volume(&Phantom::generate(s).unwrap(), &p, &imaging, Some(10), 25 + i as u16, 1));
        }
        assert_eq!((&ds.images, &ds.labels, &ds.volume), (&alone.images, &alone.labels, &alone.volume));
        let mut ids = ds.volume.clone();
        ids.dedup();
        assert_eq!(ids, vec![25, 26]);
        let err = build_volumes(&specs, u16::MAX, 1, &patients, &p, &imaging, None, |_, _| {}).unwrap_err();
        assert!(err.to_string().contains("more than u16 holds"), "{err}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn look_alikes_are_the_views_one_pitch_away_and_on_the_other_side() {
        let spec = sim_probe::PhantomSpec { size: sim_probe::PhantomSize::Small, session: 1, ..Default::default() };
        let ph = Phantom::generate(&spec).unwrap();
        let poses = look_alike_poses(&ph, 3, 9);
        // 3 views × 2 levels + PSL and PSAP mirrored, 3 copies each.
        assert_eq!(poses.len(), 8 * 3);
        let (sn, cs) = ph.session.yaw_deg.to_radians().sin_cos();
        // (lateral, along) of `p` from `q` in the anatomy (mm).
        let frame = |p: &Pose, q: &Pose| {
            let (dx, dy) =
                ((p.translation[0] - q.translation[0]) * 1000.0, (p.translation[1] - q.translation[1]) * 1000.0);
            (cs * dx + sn * dy, -sn * dx + cs * dy)
        };
        let tsp = ph.view(StdView::Tsp);
        for (k, &(v, kind, p)) in poses.iter().enumerate() {
            let goal = ph.view(v);
            let (lat, along) = frame(&p, &goal);
            let tol = if k % 3 == 0 { 1e-6 } else { 2.0 + 1e-6 };
            match kind {
                LookAlike::Level(s) => {
                    assert!(lat.abs() <= tol && (along - s as f64 * ph.anatomy.pitch).abs() <= tol, "{v:?} {kind:?}");
                }
                LookAlike::Mirror => {
                    assert_ne!(v, StdView::Tsp);
                    let g = frame(&goal, &tsp).0;
                    assert!((frame(&p, &tsp).0 + g).abs() <= tol && along.abs() <= tol, "{v:?}: {lat} vs {g}");
                }
            }
            // On the skin, upright like the candidates; a level away is always background
            // (a pitch is > 20 mm), the other side can fall in the protocol's dropped band.
            let on = ProbeKinematics::new(ph.skin.clone()).on_skin(&p);
            assert!((on.translation[2] - p.translation[2]).abs() < 1e-9);
            if matches!(kind, LookAlike::Level(_)) {
                assert_eq!(
                    Protocol::default().label(&p, &ph.views, |_| 1.0),
                    Some(Class::Background),
                    "{v:?} {kind:?}"
                );
            }
        }
        let background = poses
            .iter()
            .filter(|(_, _, p)| Protocol::default().label(p, &ph.views, |_| 1.0) == Some(Class::Background))
            .count();
        assert!(background >= 18, "{background}");
        // As hard negatives they join a volume's backgrounds (not capped) and nothing else.
        let imaging = ImagingParams::default();
        let plain = build_volume(&ph, &Protocol::default(), &imaging, Some(20), 0, 1);
        let hard = build_volume(&ph, &Protocol { hard_negatives: 3, ..Protocol::default() }, &imaging, Some(20), 0, 1);
        let (a, b) = (plain.counts(), hard.counts());
        assert_eq!((a[0], a[1], a[2], a[3] + background), (b[0], b[1], b[2], b[3]));
        assert_eq!(&hard.images[..plain.images.len()], &plain.images[..]);
    }
}
