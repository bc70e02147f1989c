//! v2 anatomy: T12 with its ribs, L1–L5 each with its own morphometry, the sacrum and the
//! posterior iliac crests, placed along a lordotic, slightly curved and rotated spine, rasterised
//! into a label grid; soft tissue (skin, fat with septa, fascia, paraspinal muscle with fibres)
//! follows from the depth below the skin. Lengths are millimetres, world frame (x lateral,
//! y cranial, z up; the patient prone), angles radians unless named `_deg`.

use crate::geom::{Mat3, Vec3, add, dot, scale, sub};
use crate::noise::{Rng, mix, value3};
use serde::{Deserialize, Serialize};

/// Rounded mean dimensions (mm) of one vertebra, after Panjabi et al., "Human lumbar vertebrae:
/// quantitative three-dimensional anatomy", Spine 17(3):299–306, 1992 (Tables 1–3: body height,
/// width and depth, spinous process length and height, interfacet width, transverse process
/// span) and Panjabi et al., "Thoracic human vertebrae", Spine 16(8):888–901, 1991 for T12.
/// Interlaminar window heights follow the caudal increase CT morphometry reports (about 10 mm
/// at L1–L2 to 17 mm at L5–S1). Representative values, rounded; not a copy of every entry.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Morphometry {
    /// Vertebral body: posterior height, width, depth.
    pub body_height: f64,
    pub body_width: f64,
    pub body_depth: f64,
    /// Spinous process: cranio-caudal height at the tip, posterior length beyond the laminae
    /// (its "depth"), medio-lateral thickness.
    pub sp_height: f64,
    pub sp_length: f64,
    pub sp_thickness: f64,
    /// One lamina: cranio-caudal height and medio-lateral width.
    pub lamina_height: f64,
    pub lamina_width: f64,
    /// The interlaminar window below this level: height and width.
    pub window_height: f64,
    pub window_width: f64,
    /// Distance between the left and right facet joints (centre to centre).
    pub facet_width: f64,
    /// Transverse process: tip distance from the midline.
    pub tp_span: f64,
    /// Disc height below the body.
    pub disc: f64,
}

impl Morphometry {
    /// The fields in [`SOURCE`]'s column order.
    pub fn to_array(&self) -> [f64; 13] {
        [
            self.body_height,
            self.body_width,
            self.body_depth,
            self.sp_height,
            self.sp_length,
            self.sp_thickness,
            self.lamina_height,
            self.lamina_width,
            self.window_height,
            self.window_width,
            self.facet_width,
            self.tp_span,
            self.disc,
        ]
    }
}

/// T12, L1 … L5.
pub const LEVEL_NAMES: [&str; 6] = ["T12", "L1", "L2", "L3", "L4", "L5"];

const fn m(v: [f64; 13]) -> Morphometry {
    Morphometry {
        body_height: v[0],
        body_width: v[1],
        body_depth: v[2],
        sp_height: v[3],
        sp_length: v[4],
        sp_thickness: v[5],
        lamina_height: v[6],
        lamina_width: v[7],
        window_height: v[8],
        window_width: v[9],
        facet_width: v[10],
        tp_span: v[11],
        disc: v[12],
    }
}

/// The source table, T12 … L5 (see [`Morphometry`]).
pub const SOURCE: [Morphometry; 6] = [
    //  body h, w, d | SP h, len, thick | lamina h, w | window h, w | facets | TP | disc
    m([23.0, 38.0, 30.0, 20.0, 24.0, 6.0, 22.0, 10.0, 8.0, 14.0, 20.0, 24.0, 6.0]),
    m([25.0, 40.0, 33.0, 22.0, 28.0, 6.0, 23.0, 11.0, 10.0, 16.0, 22.0, 32.0, 9.0]),
    m([26.0, 42.0, 34.0, 23.0, 30.0, 6.5, 24.0, 11.5, 11.0, 18.0, 24.0, 38.0, 10.0]),
    m([26.5, 45.0, 35.0, 23.0, 30.0, 7.0, 24.0, 12.0, 13.0, 21.0, 27.0, 44.0, 11.0]),
    m([26.0, 47.0, 35.0, 21.0, 27.0, 7.0, 23.0, 12.5, 15.0, 24.0, 32.0, 41.0, 11.0]),
    m([24.0, 49.0, 34.0, 17.0, 22.0, 7.5, 21.0, 13.0, 17.0, 28.0, 38.0, 42.0, 10.0]),
];

/// Per-level variation (1σ, relative) of each [`SOURCE`] column beyond the subject's size
/// factor: about half of the source's between-subject SDs, which also hold the shared size.
/// Interlaminar windows vary most (their SDs are 2–3 mm on means of 8–17 mm).
const LEVEL_CV: [f64; 13] = [0.03, 0.03, 0.03, 0.07, 0.07, 0.07, 0.05, 0.05, 0.12, 0.08, 0.05, 0.07, 0.08];

/// Slope of the laminae (rad): their cranial edge lies deeper (the shingles of a PSL image).
const LAMINA_SLOPE: f64 = 0.38;
/// Caudal tilt of the spinous processes from the posterior axis (rad).
const SP_TILT: f64 = 0.35;
/// How far a lamina reaches above its arch centre, and the sacrum's top above S1's (mm, ×scale).
const LAMINA_UP: f64 = 9.0;
const SACRUM_TOP: f64 = 13.0;

/// Segmental lordosis (deg) between T12–L1, L1–L2, …, L5–S1, standing; prone flattens it.
const LORDOSIS_DEG: [f64; 6] = [2.0, 5.0, 8.0, 10.0, 13.0, 16.0];

/// One subject's anatomy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Subject {
    /// Overall size factor (all lengths), correlated across levels.
    pub scale: f64,
    /// Per level T12 … L5, scaled and jittered.
    pub levels: Vec<Morphometry>,
    /// Left / right factors of the lateral dimensions (facet offset, lamina width, TP span) per
    /// level, so no side mirrors the other.
    pub left: Vec<f64>,
    pub right: Vec<f64>,
    /// Left / right shifts (mm) of each lamina's caudal edge and inferior articular process:
    /// the two halves of a window differ in height.
    pub left_shift: Vec<f64>,
    pub right_shift: Vec<f64>,
    /// How much of the standing lordosis remains prone (0.4–0.9).
    pub lordosis: f64,
    /// Axial rotation of the lumbar spine (deg) and its change per level.
    pub axial_rotation_deg: f64,
    pub axial_twist_deg: f64,
    /// Lateral curvature: peak lateral offset (mm) of a half-sine over the lumbar spine.
    pub lateral_curve: f64,
    /// Depth of the L3 lamina below the skin (mm).
    pub lamina_depth: f64,
    pub fat: f64,
    pub skin_curvature: f64,
    pub spine_x: f64,
    /// The iliac crests: lateral distance (mm) and height offsets, left / right.
    pub iliac: [f64; 2],
    pub texture_seed: u64,
    /// Paraspinal muscle bulk along the spine: amplitude (mm) and phase of a wave of about two
    /// levels' length, so the skin-to-lamina depth differs from level to level.
    pub muscle_bulk: [f64; 2],
    /// Left-minus-right paraspinal thickness (mm): a constant part, the amplitude of a part
    /// that changes along the spine, and its phase. Multifidus asymmetry of a few mm (often over
    /// 10 % in low-back-pain patients) starts at the spinous processes.
    pub muscle_asymmetry: [f64; 3],
}

impl Subject {
    pub fn of(seed: u64, subject: u32) -> Subject {
        let mut r = Rng::new(mix(seed ^ 0x0002_5b1e_c700) ^ mix(0xa11_0000 + subject as u64));
        // Size correlates across levels (one factor) with a small independent part per level.
        let scale = (1.0 + 0.06 * r.normal()).clamp(0.86, 1.14);
        let levels = SOURCE
            .iter()
            .map(|src| {
                let mut v = src.to_array();
                for (x, cv) in v.iter_mut().zip(LEVEL_CV) {
                    *x *= scale * (1.0 + cv * r.normal().clamp(-2.0, 2.0));
                }
                m(v)
            })
            .collect();
        // Facet tropism and unequal laminae are common; ±10 % (1σ) per side and level.
        let side = |r: &mut Rng| (0..6).map(|_| 1.0 + 0.10 * r.normal().clamp(-2.0, 2.0)).collect::<Vec<_>>();
        let left = side(&mut r);
        let right = side(&mut r);
        let shift = |r: &mut Rng| (0..6).map(|_| 2.5 * r.normal().clamp(-2.0, 2.0)).collect::<Vec<_>>();
        let left_shift = shift(&mut r);
        let right_shift = shift(&mut r);
        Subject {
            scale,
            levels,
            left,
            right,
            left_shift,
            right_shift,
            lordosis: r.range(0.4, 0.9),
            axial_rotation_deg: r.range(-6.0, 6.0),
            axial_twist_deg: r.range(-1.5, 1.5),
            lateral_curve: r.range(-6.0, 6.0),
            lamina_depth: r.range(38.0, 52.0),
            fat: r.range(5.0, 18.0),
            skin_curvature: r.range(0.0015, 0.0035),
            spine_x: r.range(-5.0, 5.0),
            iliac: [r.range(44.0, 54.0), r.range(44.0, 54.0)],
            texture_seed: r.next_u64(),
            muscle_bulk: [r.range(1.0, 3.5), r.range(0.0, std::f64::consts::TAU)],
            muscle_asymmetry: [3.0 * r.normal().clamp(-2.0, 2.0), 1.5 * r.normal().clamp(-2.0, 2.0), r.range(0.0, 6.3)],
        }
    }

    /// Mean distance between neighbouring vertebrae (body height + disc), mm.
    pub fn mean_pitch(&self) -> f64 {
        self.levels[1..].iter().map(|l| l.body_height + l.disc).sum::<f64>() / 5.0
    }
}

/// A session's changes to its subject: v1's (offset and yaw, smooth deformation, gain).
pub use crate::spec::SessionChange as Session;

/// Tissue labels of the grid and of the ray march.
pub mod tissue {
    pub const GEL: u8 = 0;
    pub const SKIN: u8 = 1;
    pub const FAT: u8 = 2;
    pub const SEPTUM: u8 = 3;
    pub const FASCIA: u8 = 4;
    pub const MUSCLE: u8 = 5;
    pub const LIGAMENT: u8 = 6;
    pub const DURA: u8 = 7;
    pub const CSF: u8 = 8;
    pub const BONE: u8 = 9;
    pub const DISC: u8 = 10;
    pub const COUNT: usize = 11;
}

/// A solid, in world mm.
#[derive(Debug, Clone, Copy)]
pub enum Shape {
    /// Centre, rotation (world_from_local), radii.
    Ellipsoid(Vec3, Mat3, Vec3),
    /// Centre, rotation, half extents, corner rounding radius.
    Box(Vec3, Mat3, Vec3, f64),
    /// Segment ends and radius.
    Capsule(Vec3, Vec3, f64),
}

impl Shape {
    pub fn contains(&self, p: Vec3) -> bool {
        match *self {
            Shape::Ellipsoid(c, r, rad) => {
                let l = r.transpose().apply(sub(p, c));
                (0..3).map(|a| (l[a] / rad[a]).powi(2)).sum::<f64>() <= 1.0
            }
            Shape::Box(c, r, h, round) => {
                let l = r.transpose().apply(sub(p, c));
                let q = [0, 1, 2].map(|a| (l[a].abs() - (h[a] - round)).max(0.0));
                (0..3).all(|a| l[a].abs() <= h[a]) && dot(q, q) <= round * round
            }
            Shape::Capsule(a, b, rad) => {
                let ab = sub(b, a);
                let t = (dot(sub(p, a), ab) / dot(ab, ab).max(1e-12)).clamp(0.0, 1.0);
                let d = sub(p, add(a, scale(ab, t)));
                dot(d, d) <= rad * rad
            }
        }
    }
    /// World bounding box (min, max).
    pub fn bounds(&self) -> (Vec3, Vec3) {
        let ext = |c: Vec3, r: &Mat3, h: Vec3| {
            let e = [0, 1, 2].map(|a| (0..3).map(|b| (r.0[a][b] * h[b]).abs()).sum::<f64>());
            ([0, 1, 2].map(|a| c[a] - e[a]), [0, 1, 2].map(|a| c[a] + e[a]))
        };
        match *self {
            Shape::Ellipsoid(c, r, rad) => ext(c, &r, rad),
            Shape::Box(c, r, h, _) => ext(c, &r, h),
            Shape::Capsule(a, b, rad) => {
                ([0, 1, 2].map(|k| a[k].min(b[k]) - rad), [0, 1, 2].map(|k| a[k].max(b[k]) + rad))
            }
        }
    }
}

/// Rotation about the world x axis (a sagittal tilt), y axis, z axis.
fn rot(axis: usize, a: f64) -> Mat3 {
    let mut v = [0.0; 3];
    v[axis] = 1.0;
    Mat3::from_axis_angle(v, a)
}

/// A vertebra placed in the world: the centre of its posterior arch (where the laminae meet the
/// spinous process, mid-height) and world_from_local (u lateral, v cranial, w posterior).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    pub centre: Vec3,
    pub rotation: Mat3,
}

impl Placement {
    pub fn to_world(&self, l: Vec3) -> Vec3 {
        add(self.centre, self.rotation.apply(l))
    }
}

/// Everything the raster and the views need: the shapes with their labels, the skin, the
/// vertebrae's placements.
#[derive(Debug, Clone)]
pub struct Body {
    pub subject: Subject,
    pub session: Session,
    /// T12 … L5, then S1 (the sacrum's top).
    pub vertebrae: Vec<Placement>,
    /// (label, shape, carve): carving shapes reset bone to soft tissue (the sacral foramina).
    pub shapes: Vec<(u8, Shape, bool)>,
    /// Midline x (mm) of the volume before the subject's offset.
    pub centre: [f64; 2],
    pub skin_z0: f64,
}

impl Body {
    /// Lays out a subject's spine. `centre` = (x, y) of the L3–L4 interspace's midline (mm),
    /// `skin_z0` = the skin height there.
    pub fn new(subject: Subject, session: Session, centre: [f64; 2], skin_z0: f64) -> Body {
        let mut b = Body { subject, session, vertebrae: vec![], shapes: vec![], centre, skin_z0 };
        b.place();
        b.build_shapes();
        b
    }

    /// Session: world (x, y) → body (x, y) and back (a small rigid yaw + offset).
    fn session_frame(&self) -> (Mat3, Vec3) {
        let s = &self.session;
        let r = rot(2, s.yaw_deg.to_radians());
        (r, [self.centre[0] + s.offset[0], self.centre[1] + s.offset[1], 0.0])
    }
    fn body_to_world(&self, p: Vec3) -> Vec3 {
        let (r, t) = self.session_frame();
        let q = sub(p, [self.centre[0], self.centre[1], 0.0]);
        add(r.apply(q), t)
    }
    pub fn to_body(&self, p: Vec3) -> Vec3 {
        let (r, t) = self.session_frame();
        add(r.transpose().apply(sub(p, t)), [self.centre[0], self.centre[1], 0.0])
    }

    /// Skin height (mm) at world (x, y), the session's smooth deformation included.
    pub fn skin(&self, x: f64, y: f64) -> f64 {
        let p = self.to_body([x, y, 0.0]);
        let (u, v) = (p[0] - self.centre[0], p[1] - self.centre[1]);
        let a = &self.subject;
        let s = &self.session;
        let u0 = u - a.spine_x;
        // The midline furrow over the spinous processes, a lateral fall-off, the lower-back
        // hollow and a gentle undulation.
        self.skin_z0
            - a.skin_curvature * u0 * u0
            - 2.5 * (-(u0 / 12.0).powi(2)).exp()
            - 4.0 * a.lordosis * (-(v / 90.0).powi(2)).exp()
            + 0.8 * (u / 23.0 + 1.0).sin() * (v / 31.0 + 2.0).sin()
            + self.muscle(u0, v)
            + s.deform_mm * (u / 37.0 + s.deform_phase[0]).sin() * (v / 53.0 + s.deform_phase[1]).sin()
    }

    /// The paraspinal muscles' extra thickness (mm) at body (u from the spine, v): a wave along
    /// the spine over both sides, and half the left-minus-right difference added to the left
    /// (u > 0) and taken from the right, fading towards the midline.
    fn muscle(&self, u0: f64, v: f64) -> f64 {
        let a = &self.subject;
        let [bulk, phase] = a.muscle_bulk;
        let [c, amp, ph] = a.muscle_asymmetry;
        let lateral = (-(u0 / 45.0).powi(2)).exp();
        lateral * bulk * (v / 24.0 + phase).sin()
            + 0.5 * (c + amp * (v / 30.0 + ph).sin()) * (u0 / 6.0).tanh() * lateral
    }

    /// Fat thickness (mm) at world (x, y).
    pub fn fat(&self, x: f64, y: f64) -> f64 {
        let p = self.to_body([x, y, 0.0]);
        let u = p[0] - self.centre[0] - self.subject.spine_x;
        self.subject.fat * (1.0 + 0.004 * u * u).min(1.8) * (0.9 + 0.1 * (p[1] / 40.0).sin())
    }

    fn place(&mut self) {
        let a = self.subject.clone();
        let lvl = &a.levels;
        // Sagittal tilt of each vertebra (cranial end up > 0), from L3 outwards: cranially the
        // lordosis lifts each level, caudally it lowers it; S1 continues the curve.
        let seg: Vec<f64> = LORDOSIS_DEG.iter().map(|d| d.to_radians() * a.lordosis).collect();
        let mut tilt = [0.0f64; 7]; // T12, L1..L5, S1
        // seg[k] is the angle between vertebra k and k + 1 (T12–L1 … L5–S1).
        for i in (0..3).rev() {
            tilt[i] = tilt[i + 1] + seg[i];
        }
        for i in 4..7 {
            tilt[i] = tilt[i - 1] - seg[i - 1];
        }
        tilt[6] -= 12f64.to_radians() * a.lordosis; // the sacrum rises caudally
        // Arch centres: from L3 up and down, each step one body + disc along the mean tilt.
        let pitch = |i: usize| lvl[i].body_height.min(28.0) + lvl[i].disc; // i above i+1
        let mut v = [0.0f64; 7];
        let mut h = [0.0f64; 7];
        // The L3–L4 interspace sits at v = 0: L3's arch half a pitch above.
        v[3] = 0.5 * pitch(3);
        for i in (0..3).rev() {
            let t = 0.5 * (tilt[i] + tilt[i + 1]);
            v[i] = v[i + 1] + pitch(i) * t.cos();
            h[i] = h[i + 1] + pitch(i) * t.sin();
        }
        for i in 4..7 {
            let t = 0.5 * (tilt[i] + tilt[i - 1]);
            let p = if i == 6 { lvl[5].body_height * 0.5 + lvl[5].disc + 14.0 * a.scale } else { pitch(i - 1) };
            v[i] = v[i - 1] - p * t.cos();
            h[i] = h[i - 1] - p * t.sin();
        }
        let z3 = self.skin_z0 - a.lamina_depth;
        let span = v[0] - v[5];
        for i in 0..7 {
            // Lateral curvature: a half sine over T12–L5 and its slope as a coronal tilt.
            let s = (v[i] - v[5]) / span;
            let lat = a.lateral_curve * (std::f64::consts::PI * s).sin();
            let coronal = a.lateral_curve * std::f64::consts::PI / span * (std::f64::consts::PI * s).cos();
            let axial = (a.axial_rotation_deg + a.axial_twist_deg * (i as f64 - 3.0)).to_radians();
            let r = rot(2, coronal.atan()).mul(&rot(0, tilt[i])).mul(&rot(1, axial));
            let c = [self.centre[0] + a.spine_x + lat, self.centre[1] + v[i], z3 + h[i]];
            self.vertebrae.push(Placement {
                centre: self.body_to_world(c),
                rotation: rot(2, self.session.yaw_deg.to_radians()).mul(&r),
            });
        }
    }

    /// Per level T12 … L5: how far its laminae reach (projected on the arch's cranial axis, mm)
    /// above and below the arch centre. The caudal edge is placed so that the window to the next
    /// lamina (L5: to the sacrum's top) is the level's `window_height`.
    pub fn laminae(&self) -> Vec<(f64, f64)> {
        let a = &self.subject;
        let up = |i: usize| if i == 6 { SACRUM_TOP * a.scale } else { LAMINA_UP * a.scale };
        (0..6)
            .map(|i| {
                let (c0, c1) = (self.vertebrae[i], self.vertebrae[i + 1]);
                let d = dot(sub(c0.centre, c1.centre), c0.rotation.col(1));
                (up(i), (d - a.levels[i].window_height - up(i + 1)).max(4.0))
            })
            .collect()
    }

    /// Level i's spinous process (T12 = 0): where it leaves the laminae and its tip (world mm).
    pub fn spinous_axis(&self, i: usize) -> (Vec3, Vec3) {
        let pl = &self.vertebrae[i];
        let l = &self.subject.levels[i];
        let down = self.laminae()[i].1;
        let dir = rot(0, SP_TILT).apply([0.0, 0.0, 1.0]);
        let base = [0.0, -0.3 * down, 0.0];
        (pl.to_world(base), pl.to_world(add(base, scale(dir, l.sp_length))))
    }

    /// The sacrum (a continuous plate, tapering caudally, with the median crest's tubercles and
    /// four pairs of posterior foramina) and the posterior iliac crests beside it.
    fn sacrum_shapes(&self) -> Vec<(u8, Shape, bool)> {
        use tissue::*;
        let a = &self.subject;
        let mut out: Vec<(u8, Shape, bool)> = vec![];
        let s1 = self.vertebrae[6];
        let l5 = &a.levels[5];
        let sw = |p: Vec3| s1.to_world(p);
        for k in 0..4 {
            let kv = -(k as f64) * 22.0 * a.scale;
            let half_w = (0.5 * l5.facet_width + 8.0 - 5.0 * k as f64) * a.scale;
            out.push((
                BONE,
                Shape::Box(sw([0.0, kv, -3.0]), s1.rotation, [half_w, SACRUM_TOP * a.scale, 4.0], 2.0),
                false,
            ));
            out.push((BONE, Shape::Ellipsoid(sw([0.0, kv + 2.0, 3.0]), s1.rotation, [3.5, 7.0, 4.5 * a.scale]), false));
            for sg in [-1.0, 1.0] {
                let f = if sg > 0.0 { a.left[5] } else { a.right[5] };
                out.push((
                    0,
                    Shape::Ellipsoid(
                        sw([sg * (19.0 - 1.5 * k as f64) * a.scale * f, kv - 11.0 * a.scale, -3.0]),
                        s1.rotation,
                        [3.5, 3.5, 6.0],
                    ),
                    true,
                ));
            }
        }
        // Posterior iliac crests lateral to L5–S1, rising from deep laterally to the posterior
        // superior iliac spines, each side its own distance.
        for (sg, d) in [(-1.0, a.iliac[1]), (1.0, a.iliac[0])] {
            let c = sw([sg * d * a.scale, 8.0 * a.scale, 2.0]);
            let r = s1.rotation.mul(&rot(1, sg * 0.5)).mul(&rot(0, -0.25));
            out.push((BONE, Shape::Ellipsoid(c, r, [9.0 * a.scale, 34.0 * a.scale, 14.0 * a.scale]), false));
        }
        out
    }

    fn build_shapes(&mut self) {
        use tissue::*;
        let a = self.subject.clone();
        let mut out: Vec<(u8, Shape, bool)> = vec![];
        let lam = self.laminae();
        for (i, pl) in self.vertebrae[..6].iter().enumerate() {
            let l = &a.levels[i];
            let w = |p: Vec3| pl.to_world(p);
            let rl = |extra: &Mat3| pl.rotation.mul(extra);
            let sides = [(-1.0, a.right[i]), (1.0, a.left[i])];
            let (up, down0) = lam[i];
            for (sg, f) in sides {
                let down = down0 + if sg > 0.0 { a.left_shift[i] } else { a.right_shift[i] };
                // Laminae: shingles from the spinous process out to the facets, sloping down
                // cranially; their cranial and caudal edges leave exactly the source's window.
                let lw = l.lamina_width * f;
                let cu = sg * (0.5 * l.sp_thickness + 0.5 * lw);
                let half_v = 0.5 * (up + down) / LAMINA_SLOPE.cos();
                let r = rl(&rot(0, -LAMINA_SLOPE).mul(&rot(1, sg * 0.12)));
                let c = [cu, 0.5 * (up - down), -2.5];
                out.push((BONE, Shape::Box(w(c), r, [0.5 * lw + 1.0, half_v, 2.5], 0.8), false));
                // Articular processes on the facet line: superior (cranial, lateral) and inferior
                // (caudal, reaching down to the next level's superior process).
                let fu = sg * 0.5 * l.facet_width * f;
                out.push((
                    BONE,
                    Shape::Ellipsoid(
                        w([fu + sg * 2.0, up - 2.0, -3.5]),
                        rl(&rot(0, -0.3)),
                        [3.5 * a.scale, 7.0 * a.scale, 6.0 * a.scale],
                    ),
                    false,
                ));
                out.push((
                    BONE,
                    Shape::Ellipsoid(
                        w([fu + sg * 0.5, -down - 3.0, -2.0]),
                        rl(&rot(0, 0.2)),
                        [2.8 * a.scale, 6.5 * a.scale, 5.0 * a.scale],
                    ),
                    false,
                ));
                // Pedicle down to the body, transverse process out to its tip.
                out.push((
                    BONE,
                    Shape::Capsule(
                        w([fu * 0.9, 0.25 * up, -7.0]),
                        w([sg * 0.32 * l.body_width, 0.3 * up, -20.0]),
                        4.0 * a.scale,
                    ),
                    false,
                ));
                let tp_r = if i == 0 { 3.0 } else { 3.5 + 0.3 * (i as f64 - 1.0).min(2.0) } * a.scale;
                out.push((
                    BONE,
                    Shape::Capsule(w([fu, 0.2 * up, -9.0]), w([sg * l.tp_span * f, 0.1 * up, -11.0]), tp_r),
                    false,
                ));
                if i == 0 {
                    // The 12th rib: from the T12 transverse process laterally and caudally.
                    let tip = w([sg * (l.tp_span * f - 2.0), 0.0, -10.0]);
                    let end = w([sg * (l.tp_span + 70.0 * a.scale) * f, -28.0 * a.scale, -24.0]);
                    out.push((BONE, Shape::Capsule(tip, end, 5.0 * a.scale), false));
                }
            }
            // Spinous process: a midline plate projecting posteriorly and caudally, its tip
            // rounded; the supraspinous/interspinous ligament below it.
            let sp_r = rl(&rot(0, SP_TILT));
            let half = [0.5 * l.sp_thickness, 0.5 * l.sp_height, 0.5 * l.sp_length + 1.0];
            let (base, tip) = self.spinous_axis(i);
            // From 2 mm inside the laminae out to the tip.
            let sp_c = add(base, scale(sub(tip, base), 0.5 - 1.0 / l.sp_length));
            out.push((BONE, Shape::Box(sp_c, sp_r, half, 2.5 * a.scale), false));
            out.push((
                LIGAMENT,
                Shape::Box(
                    w([0.0, -down0 - 0.5 * l.window_height, 0.4 * l.sp_length]),
                    sp_r,
                    [2.0, 0.5 * l.window_height + 4.0, 0.45 * l.sp_length],
                    1.0,
                ),
                false,
            ));
            // Ligamentum flavum across the window below, dura and CSF in the canal.
            out.push((
                LIGAMENT,
                Shape::Box(
                    w([0.0, -down0 - 0.5 * l.window_height, -5.0]),
                    rl(&rot(0, -0.2)),
                    [0.5 * l.window_width, 0.5 * l.window_height + 2.0, 1.2],
                    0.5,
                ),
                false,
            ));
            let canal_c = w([0.0, -0.1 * down0, -14.0]);
            let canal_len = 0.5 * (l.body_height + l.disc) + 2.0;
            out.push((DURA, Shape::Ellipsoid(canal_c, pl.rotation, [10.0 * a.scale, canal_len + 6.0, 7.5]), false));
            out.push((CSF, Shape::Ellipsoid(canal_c, pl.rotation, [9.0 * a.scale, canal_len + 5.0, 6.5]), false));
            // Vertebral body (the "anterior complex") and its disc below.
            let body_c = w([0.0, 0.2 * up, -22.0 - 0.5 * l.body_depth]);
            out.push((
                BONE,
                Shape::Box(body_c, pl.rotation, [0.5 * l.body_width, 0.5 * l.body_height, 0.5 * l.body_depth], 6.0),
                false,
            ));
            let disc_c = w([0.0, 0.2 * up - 0.5 * (l.body_height + l.disc), -22.0 - 0.5 * l.body_depth]);
            out.push((
                DISC,
                Shape::Box(
                    disc_c,
                    pl.rotation,
                    [0.5 * l.body_width - 1.0, 0.5 * l.disc, 0.5 * l.body_depth - 1.0],
                    4.0,
                ),
                false,
            ));
        }
        out.extend(self.sacrum_shapes());
        self.shapes = out;
    }
}

/// The label grid: `dims` voxels of `spacing` mm from `origin` (world mm), x fastest.
#[derive(Debug, Clone)]
pub struct Labels {
    pub dims: [usize; 3],
    pub spacing: f64,
    pub origin: Vec3,
    pub data: Vec<u8>,
    /// Backscatter modulation ×1/128 (muscle fibres along the spine, tissue texture).
    pub texture: Vec<u8>,
}

impl Labels {
    /// Rasterises the body: bone and special structures from the shapes, soft tissue from the
    /// depth below the skin. Gel (0) above the skin.
    pub fn rasterise(body: &Body, dims: [usize; 3], spacing: f64, origin: Vec3) -> Labels {
        use tissue::*;
        let [nx, ny, nz] = dims;
        let mut data = vec![GEL; nx * ny * nz];
        let seed = body.subject.texture_seed;
        // Soft tissue by depth, per column.
        for j in 0..ny {
            for i in 0..nx {
                let (x, y) = (origin[0] + i as f64 * spacing, origin[1] + j as f64 * spacing);
                let skin = body.skin(x, y);
                let fat = body.fat(x, y);
                for k in 0..nz {
                    let z = origin[2] + k as f64 * spacing;
                    let d = skin - z;
                    let t = if d < 0.0 {
                        GEL
                    } else if d < 1.8 {
                        SKIN
                    } else if d < 1.8 + fat {
                        // Septa: thin fibrous sheets roughly parallel to the skin.
                        let s = value3(seed ^ 0x5e97a, x as f32 / 9.0, y as f32 / 14.0, d as f32 / 2.2);
                        if (s - 0.5).abs() < 0.035 { SEPTUM } else { FAT }
                    } else if d < 3.0 + fat {
                        FASCIA
                    } else {
                        // The thoracolumbar fascia's deep layer between the muscle groups.
                        let u = (x - body.centre[0] - body.subject.spine_x).abs();
                        if (u - 26.0 - 4.0 * ((d - fat) / 20.0)).abs() < 0.6 && d > fat + 8.0 { FASCIA } else { MUSCLE }
                    };
                    data[i + nx * (j + ny * k)] = t;
                }
            }
        }
        // Texture: fibres along the spine (long in y) in muscle, coarse lobules elsewhere.
        let mut texture = vec![128u8; nx * ny * nz];
        for k in 0..nz {
            let z = (origin[2] + k as f64 * spacing) as f32;
            for j in 0..ny {
                let y = (origin[1] + j as f64 * spacing) as f32;
                for i in 0..nx {
                    let n = i + nx * (j + ny * k);
                    let x = (origin[0] + i as f64 * spacing) as f32;
                    let t = data[n];
                    let m = match t {
                        MUSCLE => {
                            let fib = value3(seed ^ 0xf1b3, x / 1.6, y / 14.0, z / 1.1);
                            let coarse = value3(seed ^ 0xc0a5, x / 9.0, y / 20.0, z / 6.0);
                            (0.35 + 1.3 * fib * fib) * (0.7 + 0.6 * coarse)
                        }
                        FAT | SKIN => 0.6 + 0.8 * value3(seed ^ 0xfa7, x / 3.0, y / 3.0, z / 2.0),
                        _ => 1.0,
                    };
                    texture[n] = (m * 128.0).round().clamp(1.0, 255.0) as u8;
                }
            }
        }
        let mut lab = Labels { dims, spacing, origin, data, texture };
        // Order: ligament/dura/csf/disc first, bone over them, then the carving.
        let order = |t: u8| match t {
            DURA => 0,
            CSF => 1,
            LIGAMENT | DISC => 2,
            _ => 3,
        };
        let mut shapes = body.shapes.clone();
        shapes.sort_by_key(|(t, _, carve)| (*carve as u8, order(*t)));
        for (t, s, carve) in &shapes {
            lab.paint(s, |old| {
                if *carve {
                    if old == BONE { Some(MUSCLE) } else { None }
                } else if old == GEL || old == SKIN {
                    None // nothing pierces the skin
                } else {
                    Some(*t)
                }
            });
        }
        lab
    }

    fn paint(&mut self, s: &Shape, f: impl Fn(u8) -> Option<u8>) {
        let (lo, hi) = s.bounds();
        let idx = |p: f64, a: usize| ((p - self.origin[a]) / self.spacing).floor();
        let range = |a: usize| {
            let i0 = idx(lo[a], a).max(0.0) as usize;
            let i1 = (idx(hi[a], a) + 1.0).min(self.dims[a] as f64 - 1.0);
            if i1 < 0.0 { (1, 0) } else { (i0, i1 as usize) }
        };
        let (rx, ry, rz) = (range(0), range(1), range(2));
        let [nx, ny, _] = self.dims;
        for k in rz.0..=rz.1 {
            for j in ry.0..=ry.1 {
                for i in rx.0..=rx.1 {
                    let p = [0, 1, 2].map(|a| self.origin[a] + [i, j, k][a] as f64 * self.spacing);
                    if s.contains(p) {
                        let n = i + nx * (j + ny * k);
                        if let Some(t) = f(self.data[n]) {
                            self.data[n] = t;
                        }
                    }
                }
            }
        }
    }

    #[inline]
    fn index(&self, p: Vec3) -> Option<usize> {
        let inv = 1.0 / self.spacing;
        let f = [0, 1, 2].map(|a| (p[a] - self.origin[a]) * inv + 0.5);
        if (0..3).any(|a| !(f[a] >= 0.0 && f[a] < self.dims[a] as f64)) {
            return None;
        }
        // Non-negative here, so the casts truncate as floor does.
        Some(f[0] as usize + self.dims[0] * (f[1] as usize + self.dims[1] * f[2] as usize))
    }

    /// The label at world p (nearest voxel); gel outside.
    #[inline]
    pub fn at(&self, p: Vec3) -> u8 {
        self.index(p).map_or(tissue::GEL, |n| self.data[n])
    }

    /// The label and the backscatter modulation at world p.
    #[inline]
    pub fn at_textured(&self, p: Vec3) -> (u8, f32) {
        self.index(p).map_or((tissue::GEL, 1.0), |n| (self.data[n], self.texture[n] as f32 / 128.0))
    }

    /// The outward normal of the region of label `t` at world p (from the gradient of its
    /// indicator over ±h mm), or None where it is flat.
    pub fn normal(&self, p: Vec3, t: u8, h: f64) -> Option<Vec3> {
        let mut g = [0.0; 3];
        for a in 0..3 {
            let mut s = 0.0;
            for (sgn, off) in [(1.0, h), (-1.0, -h)] {
                // Three offsets across each axis smooth the voxel staircase.
                for d in [0.5, 1.0, 1.5] {
                    let mut q = p;
                    q[a] += off * d;
                    if self.at(q) == t {
                        s += sgn;
                    }
                }
            }
            g[a] = -s;
        }
        let n = dot(g, g).sqrt();
        (n > 0.0).then(|| scale(g, 1.0 / n))
    }
}
