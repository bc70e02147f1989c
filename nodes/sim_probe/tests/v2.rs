//! Virtual patients v2 against closed forms and the source morphometry.

use sim_probe::geom::{Mat3, Pose, Vec3};
use sim_probe::phantom::{PhantomModel, PhantomSize, PhantomSpec};
use sim_probe::v2::anatomy::{Labels, SOURCE, tissue};
use sim_probe::v2::bmode::{self, Chain, ConvexProbe, Medium, PROPS};
use sim_probe::v2::{self, SweepPlan};
use sim_probe::{Phantom, StdView};

/// The probe upright at `p` (mm), array along world +x (a transverse frame).
fn down_at(p: Vec3) -> Pose {
    Pose::new(Mat3::from_columns([0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]), p)
}

/// A clean chain: no clutter, no noise, no TGC.
fn clean() -> Chain {
    Chain { clutter_db: -300.0, noise_db: -300.0, apply_tgc: false, ..Chain::default() }
}

/// Label `below` under the plane through (0, 0, z0) with unit normal `n` (pointing up into
/// `above`), gel above z = 100; `texture` scales the diffuse backscatter (0 = specular only).
struct Layers {
    above: u8,
    below: u8,
    z0: f64,
    n: Vec3,
    texture: f32,
}

impl Medium for Layers {
    fn label(&self, p: Vec3) -> (u8, f32) {
        if p[2] > 100.0 {
            return (tissue::GEL, 1.0);
        }
        let s = self.n[0] * p[0] + self.n[1] * p[1] + self.n[2] * (p[2] - self.z0);
        (if s < 0.0 { self.below } else { self.above }, self.texture)
    }
    fn normal(&self, _p: Vec3, t: u8) -> Option<Vec3> {
        Some(if t == self.below { self.n } else { self.n.map(|c| -c) })
    }
}

#[test]
fn a_homogeneous_mediums_echo_falls_as_exp_of_minus_2_alpha_f_z_before_tgc() {
    let m = Layers { above: tissue::MUSCLE, below: tissue::MUSCLE, z0: 0.0, n: [0.0, 0.0, 1.0], texture: 1.0 };
    let probe = ConvexProbe { lines: 128, depth: 60.0, ..ConvexProbe::default() };
    let f = bmode::simulate(&m, &down_at([0.0, 0.0, 100.0]), &probe, &clean(), 3, 4);
    // Mean echo power over the central lines, in 5 mm depth bins from 10 mm.
    let ns = f.samples;
    let bin = |d0: f64| {
        let (s0, s1) = ((d0 / probe.axial_step) as usize, ((d0 + 5.0) / probe.axial_step) as usize);
        let (mut sum, mut n) = (0.0, 0.0);
        for l in 16..112 {
            for s in s0..s1.min(ns) {
                sum += (f.envelope[l * ns + s] as f64).powi(2);
                n += 1.0;
            }
        }
        sum / n
    };
    let alpha = bmode::nepers_per_mm(PROPS[tissue::MUSCLE as usize].attenuation, probe.frequency);
    let d: Vec<f64> = (0..8).map(|k| 12.5 + 5.0 * k as f64).collect();
    let p: Vec<f64> = (0..8).map(|k| bin(10.0 + 5.0 * k as f64).ln()).collect();
    // Least-squares slope of ln(power) against depth: power ∝ exp(−4αfz), amplitude exp(−2αfz).
    let (md, mp) = (d.iter().sum::<f64>() / 8.0, p.iter().sum::<f64>() / 8.0);
    let slope = d.iter().zip(&p).map(|(a, b)| (a - md) * (b - mp)).sum::<f64>()
        / d.iter().map(|a| (a - md).powi(2)).sum::<f64>();
    let amplitude_slope = slope / 2.0;
    assert!(
        (amplitude_slope / (-2.0 * alpha) - 1.0).abs() < 0.05,
        "amplitude falls at {amplitude_slope:.5}/mm, closed form −2αf = {:.5}/mm",
        -2.0 * alpha
    );
}

/// The peak echo of the central line within ±2 mm of the depth where it meets the plane.
fn plane_peak(below: u8, tilt_deg: f64) -> f64 {
    let t = tilt_deg.to_radians();
    // Tilted in the image plane (about the probe's x = world y).
    let m = Layers { above: tissue::CSF, below, z0: 70.0, n: [t.sin(), 0.0, t.cos()], texture: 0.0 };
    // A pencil beam (no lateral spread), so a tilted plane's echo is not smeared across lines.
    let probe = ConvexProbe { lines: 129, depth: 40.0, lateral_sigma: 1e-3, ..ConvexProbe::default() };
    let f = bmode::simulate(&m, &down_at([0.0, 0.0, 100.0]), &probe, &clean(), 5, 6);
    let l = 64; // the central line, straight down
    let s0 = ((30.0 - 2.0) / probe.axial_step) as usize;
    let s1 = ((30.0 + 2.0) / probe.axial_step) as usize;
    (s0..s1).map(|s| f.envelope[l * f.samples + s] as f64).fold(0.0, f64::max)
}

#[test]
fn a_planar_reflectors_echo_follows_the_impedance_contrast_and_falls_with_incidence() {
    let z = |t: u8| PROPS[t as usize].impedance;
    let r = |t: u8| bmode::reflection(z(tissue::CSF), z(t)).abs();
    // The same path above the plane, so the echo ratio is the reflection coefficients' ratio
    // (the incidence factor is 1 at normal incidence for every tissue).
    let (bone, muscle, fat) =
        (plane_peak(tissue::BONE, 0.0), plane_peak(tissue::MUSCLE, 0.0), plane_peak(tissue::FAT, 0.0));
    for (got, want, what) in [
        (bone / muscle, r(tissue::BONE) / r(tissue::MUSCLE), "bone/muscle"),
        (fat / muscle, r(tissue::FAT) / r(tissue::MUSCLE), "fat/muscle"),
    ] {
        assert!((got / want - 1.0).abs() < 0.1, "{what}: echo ratio {got:.3}, |R| ratio {want:.3}");
    }
    // Tilted bone: the echo follows the incidence factor and falls monotonically.
    let spec = PROPS[tissue::BONE as usize].specular;
    let mut last = bone;
    for deg in [10.0, 20.0, 30.0, 45.0] {
        let p = plane_peak(tissue::BONE, deg);
        let want = bmode::incidence_factor(f64::to_radians(deg), spec);
        assert!(p < last, "the echo falls with incidence: {deg}° gives {p:.3} ≥ {last:.3}");
        assert!((p / bone / want - 1.0).abs() < 0.05, "{deg}°: echo ratio {:.3}, incidence factor {want:.3}", p / bone);
        last = p;
    }
}

/// Muscle below the skin at z = 100 with a bone ball.
struct Ball {
    c: Vec3,
    r: f64,
}

impl Medium for Ball {
    fn label(&self, p: Vec3) -> (u8, f32) {
        let d = [p[0] - self.c[0], p[1] - self.c[1], p[2] - self.c[2]];
        let t = if p[2] > 100.0 {
            tissue::GEL
        } else if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= self.r * self.r {
            tissue::BONE
        } else {
            tissue::MUSCLE
        };
        (t, 1.0)
    }
    fn normal(&self, p: Vec3, _t: u8) -> Option<Vec3> {
        let d = [p[0] - self.c[0], p[1] - self.c[1], p[2] - self.c[2]];
        let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        (n > 0.0).then(|| d.map(|v| v / n))
    }
}

#[test]
fn a_swept_and_reconstructed_bone_ball_is_where_it_is_within_half_a_millimetre() {
    let ball = Ball { c: [2.3, 1.7, 62.0], r: 4.0 };
    let plan = SweepPlan::for_size(PhantomSize::Full);
    let poses: Vec<Pose> = (0..61).map(|k| down_at([0.0, -15.0 + 0.5 * k as f64, 100.0])).collect();
    let frames = v2::simulate_frames(&ball, &poses, &plan, 9, 2);
    let (origin, dims) = ([-20.0, -14.0, 50.0], [81, 57, 61]);
    let vol = v2::reconstruct_sweep(&frames, &plan, origin, dims, 0.5).unwrap();
    let v = vol.to_u8();
    // The ball's top (the bone surface facing the probe) is the brightest echo: the centroid
    // of the voxels within 3 grey levels of the maximum.
    let max = *v.iter().max().unwrap();
    let (mut c, mut n) = ([0.0; 3], 0.0);
    for (i, &g) in v.iter().enumerate() {
        if g + 3 >= max {
            let idx = [i % dims[0], (i / dims[0]) % dims[1], i / (dims[0] * dims[1])];
            for a in 0..3 {
                c[a] += origin[a] + 0.5 * idx[a] as f64;
            }
            n += 1.0;
        }
    }
    let c = c.map(|x| x / n);
    let want = [ball.c[0], ball.c[1], ball.c[2] + ball.r];
    for a in 0..3 {
        assert!(
            (c[a] - want[a]).abs() <= 0.5,
            "axis {a}: echo at {:.2} mm, the ball's top at {:.2} mm ({c:?})",
            c[a],
            want[a]
        );
    }
}

/// A sagittal strip of labels at 0.2 mm: x fixed, y ∈ [y0, y0 + 80), z ∈ [z0, z0 + 40).
fn strip(body: &v2::anatomy::Body, x: f64, y0: f64, z0: f64) -> Labels {
    Labels::rasterise(body, [1, 400, 200], 0.2, [x, y0, z0])
}

/// Along a strip, the lengths (mm) of the runs with no bone in its depth band.
fn gaps(l: &Labels) -> Vec<(f64, f64)> {
    let [_, ny, nz] = l.dims;
    let bone = |j: usize| (0..nz).any(|k| l.data[j + ny * k] == tissue::BONE);
    let mut out = vec![];
    let mut start = None;
    for j in 0..ny {
        match (bone(j), start) {
            (false, None) => start = Some(j),
            (true, Some(s)) => {
                if s > 0 {
                    out.push((l.origin[1] + s as f64 * l.spacing, (j - s) as f64 * l.spacing));
                }
                start = None;
            }
            _ => {}
        }
    }
    out
}

/// The interlaminar window below level `i` (2 = L2) on the PSL line, mm.
fn window(body: &v2::anatomy::Body, i: u8) -> f64 {
    let (x, y, _) = v2::view_site(body, StdView::Psl, i, 1.0);
    let z = body.vertebrae[i as usize].centre[2];
    let l = strip(body, x, y - 40.0, z - 9.0);
    let g = gaps(&l);
    g.iter()
        .min_by(|a, b| (a.0 + a.1 / 2.0 - y).abs().total_cmp(&(b.0 + b.1 / 2.0 - y).abs()))
        .map(|g| g.1)
        .unwrap_or(0.0)
}

#[test]
fn level_cues_window_heights_and_spinous_processes_differ_between_l2_and_l4_as_the_source() {
    for subject in [0, 5, 14] {
        let body = v2::body(&PhantomSpec { subject, model: PhantomModel::V2, ..Default::default() });
        let a = &body.subject;
        let (w2, w4) = (window(&body, 2), window(&body, 4));
        // Each window as the subject's (source × size × the level's own variation, less the
        // side's shift), within 1.5 mm: the raster's bone-free run along world y, at 0.2 mm, over
        // the laminae's sloped edges.
        let side = |i: usize| a.levels[i].window_height - a.left_shift[i];
        for (got, i) in [(w2, 2), (w4, 4)] {
            assert!(
                (got - side(i)).abs() < 1.5,
                "subject {subject} L{i}: window {got:.2} mm, anatomy {:.2} mm",
                side(i)
            );
        }
        // The spinous process's depth (its posterior length), measured in the raster along its
        // axis: L2's and L4's differ by the source's amount (their ratio within 10 %).
        let sp = |i: usize| {
            let (base, tip) = body.spinous_axis(i);
            let lab = Labels::rasterise(&body, [64, 200, 200], 0.25, [base[0] - 8.0, base[1] - 30.0, base[2] - 5.0]);
            let d = [tip[0] - base[0], tip[1] - base[1], tip[2] - base[2]];
            let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            let at = |t: f64| lab.at([0, 1, 2].map(|k| base[k] + d[k] / len * t)) == tissue::BONE;
            assert!(
                at(0.5 * len) && !at(len + 1.0),
                "subject {subject} L{i}: the raster's spinous process ends at its tip"
            );
            (0..2000).map(|k| k as f64 * 0.02).filter(|t| at(*t)).fold(0.0, f64::max)
        };
        let (s2, s4) = (sp(2), sp(4));
        let got = s2 / s4;
        let anatomy = a.levels[2].sp_length / a.levels[4].sp_length;
        assert!((got / anatomy - 1.0).abs() < 0.03, "subject {subject}: raster L2/L4 {got:.3}, anatomy {anatomy:.3}");
    }
    // Each level varies on its own (as in the source's SDs), so the source's L4 / L2 differences
    // hold for the population: the mean ratio over the benchmark's 17 subjects and more.
    let subjects: Vec<_> = (0..60).map(|s| v2::anatomy::Subject::of(0, s)).collect();
    let mean_ratio = |f: &dyn Fn(&v2::anatomy::Morphometry) -> f64, hi: usize, lo: usize| {
        subjects.iter().map(|a| f(&a.levels[hi]) / f(&a.levels[lo])).sum::<f64>() / subjects.len() as f64
    };
    for (what, f, hi, lo) in [
        ("window height L4 / L2", (&|l: &v2::anatomy::Morphometry| l.window_height) as &dyn Fn(&_) -> f64, 4, 2),
        ("spinous process length L2 / L4", &|l: &v2::anatomy::Morphometry| l.sp_length, 2, 4),
    ] {
        let got = mean_ratio(f, hi, lo);
        let source = f(&SOURCE[hi]) / f(&SOURCE[lo]);
        assert!((got / source - 1.0).abs() < 0.1, "{what}: population {got:.3}, source {source:.3}");
        // … while single subjects differ from it (the levels are not one shape scaled).
        let spread = subjects
            .iter()
            .map(|a| f(&a.levels[hi]) / f(&a.levels[lo]) / source)
            .fold(0.0f64, |m, r| m.max((r - 1.0).abs()));
        assert!(spread > 0.1, "{what}: every subject within {spread:.3} of the source's ratio");
    }
}

#[test]
fn the_sacrum_is_a_continuous_surface_below_the_last_lumbar_window() {
    let body = v2::body(&PhantomSpec { subject: 3, model: PhantomModel::V2, ..Default::default() });
    let (x, y, _) = v2::view_site(&body, StdView::Psl, 5, 1.0); // the L5–S1 window
    let s1 = body.vertebrae[6];
    let l = strip(&body, x, y - 60.0, s1.centre[2] - 20.0);
    let g = gaps(&l);
    let l5s1 = g.iter().find(|(y0, len)| (y0 + len / 2.0 - y).abs() < 5.0).expect("an L5–S1 window");
    assert!(l5s1.1 > 8.0, "L5–S1 window {:.1} mm", l5s1.1);
    // Caudal to it the sacral laminae: bone in every column for 35 mm.
    let below = g.iter().filter(|(y0, _)| *y0 < l5s1.0 - 0.5 && *y0 > l5s1.0 - 36.0).count();
    assert_eq!(below, 0, "no window in the sacrum: {g:?}");
}

#[test]
fn v2_patients_are_deterministic_whatever_the_threads_and_have_their_views() {
    let spec = PhantomSpec { size: PhantomSize::Small, model: PhantomModel::V2, subject: 1, ..Default::default() };
    let a = v2::generate(&spec, 1).unwrap();
    let b = v2::generate(&spec, 3).unwrap();
    assert_eq!(a.volume.to_u8(), b.volume.to_u8(), "same spec → same bytes");
    let ph = Phantom::generate(&spec).unwrap();
    assert_eq!(ph.volume.to_u8(), a.volume.to_u8());
    let slicer = sim_probe::Slicer::new(&ph.volume);
    let params = sim_probe::ImagingParams::default();
    for (v, img) in ph.reference_images(&slicer, &params) {
        let nz = img.iter().filter(|p| **p > 0).count() as f64 / img.len() as f64;
        assert!(nz > 0.7, "{}: {:.0} % of the reference image has data", v.name(), 100.0 * nz);
    }
    // Subjects differ; a session of a subject is close to, not equal to, its first.
    let other = v2::body(&PhantomSpec { subject: 2, ..spec });
    assert_ne!(other.subject, a.body.subject);
    let s1 = v2::body(&PhantomSpec { session: 1, ..spec });
    assert_eq!(s1.subject, a.body.subject);
    assert_ne!(s1.session, a.body.session);
}

#[test]
fn look_alikes_need_a_v2_patient() {
    let ph = Phantom::generate(&PhantomSpec { size: PhantomSize::Small, ..Default::default() }).unwrap();
    let slicer = sim_probe::Slicer::new(&ph.volume);
    assert!(sim_probe::phantom::look_alikes(&ph, &slicer, &sim_probe::ImagingParams::default()).is_err());
}

#[test]
fn realism_statistics_tell_real_frames_and_v2_sweep_frames_from_v1s_flat_fill() {
    use sim_probe::realism::{column_mask, image_stats};
    let Some(seq) = sononav_msgs::testdata::shared("plus/SpinePhantomFreehand.igs.mha") else { return };
    let seq = sim_probe::io::metaimage::Sequence::read(&seq).unwrap();
    let (w, h) = (seq.width(), seq.height());
    let f = seq.frame_pixels(10).unwrap();
    // 0.085 × 0.079 mm pixels (the device set's ImageToProbe).
    let real = image_stats(&f, w, h, [0.085, 0.079], Some(&column_mask(&f, w, h))).unwrap();
    assert!(
        real.shadow_mode_share < 0.2 && real.shadow_mean_rel < 0.25,
        "real shadows are dark and textured: {real:?}"
    );
    // v1's shadows are a flat fill; v2's sweep frames are textured like the real ones.
    let v1 = Phantom::generate(&PhantomSpec { size: PhantomSize::Small, ..Default::default() }).unwrap();
    let slicer = sim_probe::Slicer::new(&v1.volume);
    let img = slicer.slice(&v1.view(StdView::Tsp), &sim_probe::ImagingParams::default());
    let flat = image_stats(&img, 150, 150, [0.5; 2], None).unwrap();
    assert!(flat.shadow_mode_share > 0.5, "v1's flat fill: {flat:?}");
    let spec = PhantomSpec { size: PhantomSize::Small, model: PhantomModel::V2, ..Default::default() };
    let body = v2::body(&spec);
    let (dims, sp) = v2::grid(spec.size);
    let labels = Labels::rasterise(&body, dims, sp, v2::ORIGIN_MM);
    let plan = SweepPlan::for_size(PhantomSize::Full);
    let pose = v2::transverse_pose(&body, body.centre[0], body.spinous_axis(3).1[1]);
    let frame = &v2::simulate_frames(&labels, &[pose], &plan, body.subject.texture_seed, 1)[0].1;
    let (fw, fh) = plan.frame_size();
    let sim = image_stats(frame, fw, fh, [plan.pixel; 2], Some(&plan.mask())).unwrap();
    assert!(
        sim.shadow_mode_share < 0.2 && (0.02..0.25).contains(&sim.shadow_mean_rel) && sim.zero_share < 0.01,
        "{sim:?}"
    );
    for (a, b, what) in
        [(sim.speckle_contrast, real.speckle_contrast, "contrast"), (sim.acf_axial_mm, real.acf_axial_mm, "axial ACF")]
    {
        assert!(a / b < 2.5 && b / a < 2.5, "{what}: simulated {a:.3}, real {b:.3}");
    }
}
