//! Counting vertebral levels from the sacrum, as a sonographer does on a paramedian sagittal
//! sweep: the sacrum is the long continuous bone plate at the caudal end, and each interlaminar
//! window cranial to it is one level up (L5/S1, L4/L5, L3/L4, …).
//!
//! Inputs: B-mode images (u8, row = depth, column = along the array) with the probe pose of
//! each (metres, `world_from_probe`, the array along the probe's +y) and a horizontal unit axis
//! along the patient's spine (cranial positive). Output: where the sacrum's cranial edge and
//! each window lie along that axis (mm), and the fractional window index of any position along
//! it. Everything comes from the images and the robot's own kinematics: no anatomy is given.

use scan_model::Pose;

/// How bone is told from soft tissue in one image column.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoneParams {
    /// Depth (m) above which echoes are skin and fat, not bone.
    pub min_depth_m: f64,
    /// Rows averaged for the echo and for the shadow beneath it.
    pub echo_rows: usize,
    pub shadow_rows: usize,
    /// Rows skipped between the echo and its shadow.
    pub shadow_gap: usize,
    /// The echo must be at least this much brighter than its shadow (grey levels) …
    pub min_contrast: f64,
    /// … and the shadow at most this fraction of the tissue above the echo.
    pub max_shadow_ratio: f64,
}

impl Default for BoneParams {
    fn default() -> Self {
        BoneParams {
            min_depth_m: 0.015,
            echo_rows: 3,
            shadow_rows: 20,
            shadow_gap: 4,
            min_contrast: 40.0,
            max_shadow_ratio: 0.6,
        }
    }
}

/// The depth (row) of the bone surface in each column of a `width × height` image, or None
/// where the column shows no bone: the shallowest bright echo with an acoustic shadow below it.
pub fn bone_rows(
    image: &[u8],
    width: usize,
    height: usize,
    pixel_m: f64,
    p: &BoneParams,
) -> Result<Vec<Option<usize>>, LevelError> {
    if image.len() != width * height || !(pixel_m.is_finite() && pixel_m > 0.0) {
        return Err(LevelError::Image { len: image.len(), width, height });
    }
    let r0 = ((p.min_depth_m / pixel_m).ceil() as usize).max(p.echo_rows);
    let need = p.shadow_gap + p.shadow_rows;
    let rows = (0..width)
        .map(|c| {
            let px = |r: usize| image[r * width + c] as f64;
            let mean = |a: usize, n: usize| (a..a + n).map(px).sum::<f64>() / n as f64;
            let mut r = r0;
            while r + p.echo_rows + need <= height {
                let echo = mean(r, p.echo_rows);
                let shadow = mean(r + p.echo_rows + p.shadow_gap, p.shadow_rows);
                let above = mean(r - p.echo_rows.min(r), p.echo_rows.min(r).max(1));
                if echo - shadow >= p.min_contrast && shadow <= p.max_shadow_ratio * above.max(echo * 0.5) {
                    // The test passes a few rows above the echo already (the shadow's window is
                    // dark enough with the echo in it): the surface is the brightest row below.
                    let end = (r + p.echo_rows + need).min(height) - 1;
                    return (r..=end).rev().max_by(|&a, &b| px(a).total_cmp(&px(b)));
                }
                r += 1;
            }
            None
        })
        .collect();
    Ok(rows)
}

/// Bone seen along the spine: per 1 mm bin of the axis, how often a column there showed bone.
#[derive(Debug, Clone)]
pub struct Survey {
    axis: [f64; 2],
    origin: [f64; 2],
    /// Bin i covers [lo + i, lo + i + 1) mm.
    lo: i64,
    seen: Vec<u32>,
    bone: Vec<u32>,
    /// Sum of the bone surface's height (world z, mm) over the columns with bone.
    z_sum: Vec<f64>,
}

/// Where the levels lie along the survey axis (mm from the survey's origin, cranial positive).
#[derive(Debug, Clone, PartialEq)]
pub struct LevelMap {
    /// The sacrum's cranial edge.
    pub sacrum_top_mm: f64,
    /// The windows' centres, caudal first: L5/S1, L4/L5, L3/L4, …
    pub windows_mm: Vec<f64>,
    /// The bone segments found (start, end), caudal first; the first is the sacrum.
    pub segments: Vec<(f64, f64)>,
    /// The pitch (mm) the missed windows were put back with and the index extrapolates with.
    pub pitch_mm: f64,
}

/// Why a survey gave no level map.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LevelError {
    #[error("the survey saw no bone")]
    NoSacrum,
    #[error("the survey saw no window cranial to the sacrum")]
    NoWindow,
    #[error("the survey axis must be a finite, non-zero horizontal direction")]
    BadAxis,
    #[error("the lateral sweep saw no spine: no offset showed bone in enough of its image")]
    NoMidline,
    #[error("the spine's measured direction is {turn_deg:.1}° from the probe's, beyond the {limit_deg}° believed")]
    AxisTurn { turn_deg: f64, limit_deg: f64 },
    #[error("an image of {len} bytes is not {width} × {height} (or its pixel size is not positive)")]
    Image { len: usize, width: usize, height: usize },
}

impl Survey {
    /// A survey along the horizontal direction `axis` (world x, y; normalised here) through
    /// `origin` (world x, y, m).
    pub fn new(axis: [f64; 2], origin: [f64; 2]) -> Result<Survey, LevelError> {
        let n = axis[0].hypot(axis[1]);
        if !(n.is_finite() && n > 1e-9) {
            return Err(LevelError::BadAxis);
        }
        Ok(Survey { axis: [axis[0] / n, axis[1] / n], origin, lo: 0, seen: vec![], bone: vec![], z_sum: vec![] })
    }

    /// Position (mm) of a world point (m) along the axis.
    pub fn along_mm(&self, x: f64, y: f64) -> f64 {
        ((x - self.origin[0]) * self.axis[0] + (y - self.origin[1]) * self.axis[1]) * 1000.0
    }

    /// Adds one image taken at `pose` (its columns along the probe's +y, pixel (r, c) at probe
    /// (0, (c − (W−1)/2)·pixel, r·pixel)).
    pub fn add(
        &mut self,
        pose: &Pose,
        image: &[u8],
        width: usize,
        height: usize,
        pixel_m: f64,
        p: &BoneParams,
    ) -> Result<(), LevelError> {
        let rows = bone_rows(image, width, height, pixel_m, p)?;
        self.add_rows(pose, &rows, height, pixel_m);
        Ok(())
    }

    /// [`Survey::add`] with the image's [`bone_rows`] already found.
    fn add_rows(&mut self, pose: &Pose, rows: &[Option<usize>], height: usize, pixel_m: f64) {
        let width = rows.len();
        // Each column is counted at the depth of its bone, or mid-depth where there is none.
        for (c, r) in rows.iter().enumerate() {
            let y = (c as f64 - (width as f64 - 1.0) / 2.0) * pixel_m;
            let z = r.unwrap_or(height / 2) as f64 * pixel_m;
            let w = pose.transform_point([0.0, y, z]);
            let s = self.along_mm(w[0], w[1]).floor() as i64;
            self.count(s, r.map(|_| w[2] * 1000.0));
        }
    }

    fn count(&mut self, s: i64, bone_z: Option<f64>) {
        if self.seen.is_empty() {
            self.lo = s;
        }
        if s < self.lo {
            let k = (self.lo - s) as usize;
            self.seen.splice(0..0, std::iter::repeat_n(0, k));
            self.bone.splice(0..0, std::iter::repeat_n(0, k));
            self.z_sum.splice(0..0, std::iter::repeat_n(0.0, k));
            self.lo = s;
        }
        let i = (s - self.lo) as usize;
        if i >= self.seen.len() {
            self.seen.resize(i + 1, 0);
            self.bone.resize(i + 1, 0);
            self.z_sum.resize(i + 1, 0.0);
        }
        self.seen[i] += 1;
        if let Some(z) = bone_z {
            self.bone[i] += 1;
            self.z_sum[i] += z;
        }
    }

    /// Per bin: (position of its centre in mm, bone fraction, mean bone height in mm or NaN),
    /// bins never seen left out.
    pub fn profile(&self) -> Vec<(f64, f64, f64)> {
        (0..self.seen.len())
            .filter(|&i| self.seen[i] > 0)
            .map(|i| {
                let b = self.bone[i] as f64;
                ((self.lo + i as i64) as f64 + 0.5, b / self.seen[i] as f64, self.z_sum[i] / b)
            })
            .collect()
    }

    /// The level map. A bin is lamina (or sacrum) where at least half its columns show bone
    /// no more than `deep_mm` below the highest bone within `envelope_mm` of it: through an
    /// interlaminar window the beam reaches deeper bone or none. Runs of such bins (gaps up to
    /// `merge_mm` closed, runs under `min_mm` dropped) are the segments; two windows closer than
    /// `min_pitch_mm` are one. The sacrum is the caudal-most segment that does not lie more
    /// than `max_sacrum_drop_mm` below the next and is not a piece shorter than `fragment_mm`
    /// with nothing seen beyond it: the survey must begin caudal to it, where the
    /// paramedian line has left the sacral plate. Where two windows are more than
    /// `fill_above` pitches apart, the windows missed between them are put back evenly (the
    /// pitch: the median spacing within `pitch_band` of `prior_pitch_mm`, else the prior).
    pub fn levels(&self, p: &LevelParams) -> Result<LevelMap, LevelError> {
        let prof = self.profile();
        let h: Vec<Option<f64>> = prof.iter().map(|&(_, f, z)| (f >= p.min_fraction).then_some(z)).collect();
        let w = p.envelope_mm.round() as usize;
        let lamina: Vec<bool> = (0..h.len())
            .map(|i| {
                let Some(z) = h[i] else { return false };
                let top =
                    h[i.saturating_sub(w)..(i + w + 1).min(h.len())].iter().flatten().fold(f64::MIN, |a, &b| a.max(b));
                z >= top - p.deep_mm
            })
            .collect();
        let mut segs: Vec<(f64, f64)> = vec![];
        for (i, &(s, _, _)) in prof.iter().enumerate() {
            if !lamina[i] {
                continue;
            }
            match segs.last_mut() {
                Some(last) if s - 0.5 - last.1 <= p.merge_mm => last.1 = s + 0.5,
                _ => segs.push((s - 0.5, s + 0.5)),
            }
        }
        segs.retain(|(a, b)| b - a >= p.min_mm);
        // Bone far below the bone cranial to it at the caudal end is not the sacrum's plate
        // (the pelvis, or the sacrum's deep part where the probe tilts over the buttocks).
        let height = |(a, b): (f64, f64)| {
            let z: Vec<f64> = prof.iter().filter(|q| q.0 > a && q.0 < b && q.2.is_finite()).map(|q| q.2).collect();
            z.iter().sum::<f64>() / z.len().max(1) as f64
        };
        // Nor is a short piece of bone that the beam saw nothing beyond, caudal to it.
        let empty = |a: f64, b: f64| {
            let f: Vec<f64> = prof.iter().filter(|q| q.0 > a && q.0 < b).map(|q| q.1).collect();
            f.iter().sum::<f64>() < 0.1 * f.len() as f64
        };
        while segs.len() >= 2
            && (height(segs[0]) < height(segs[1]) - p.max_sacrum_drop_mm
                || (segs[0].1 - segs[0].0 < p.fragment_mm && empty(segs[0].1, segs[1].0)))
        {
            segs.remove(0);
        }
        // Windows closer than a pitch are one: join the segments around the nearer of them.
        let mut i = 1;
        while i + 1 < segs.len() {
            let before = 0.5 * (segs[i - 1].1 + segs[i].0);
            let after = 0.5 * (segs[i].1 + segs[i + 1].0);
            if after - before < p.min_pitch_mm {
                let (a, b) = (segs[i].0 - segs[i - 1].1, segs[i + 1].0 - segs[i].1);
                if a <= b {
                    segs[i - 1].1 = segs[i].1;
                    segs.remove(i);
                } else {
                    segs[i].1 = segs[i + 1].1;
                    segs.remove(i + 1);
                }
            } else {
                i += 1;
            }
        }
        let Some(&(_, top)) = segs.first() else { return Err(LevelError::NoSacrum) };
        let found: Vec<f64> = segs.windows(2).map(|w| 0.5 * (w[0].1 + w[1].0)).collect();
        if found.is_empty() {
            return Err(LevelError::NoWindow);
        }
        // The pitch: the median spacing of the windows found that could be one pitch, else
        // the prior. Over the facet columns and where laminae overlap, a window shows no
        // deeper bone: a spacing of several pitches has windows missed in it, put back evenly.
        let mut one: Vec<f64> = found
            .windows(2)
            .map(|w| w[1] - w[0])
            .filter(|d| (p.prior_pitch_mm * p.pitch_band[0]..=p.prior_pitch_mm * p.pitch_band[1]).contains(d))
            .collect();
        one.sort_by(f64::total_cmp);
        let pitch = one.get(one.len() / 2).copied().unwrap_or(p.prior_pitch_mm);
        let mut windows_mm = vec![found[0]];
        for w in found.windows(2) {
            let d = w[1] - w[0];
            if d > p.fill_above * pitch {
                let n = (d / pitch).round().max(1.0) as usize;
                windows_mm.extend((1..n).map(|k| w[0] + d * k as f64 / n as f64));
            }
            windows_mm.push(w[1]);
        }
        Ok(LevelMap { sacrum_top_mm: top, windows_mm, segments: segs, pitch_mm: pitch })
    }
}

/// How a survey's bone profile is cut into levels (see [`Survey::levels`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LevelParams {
    /// A bin is bone where at least this share of the columns that saw it showed bone there.
    pub min_fraction: f64,
    pub envelope_mm: f64,
    pub deep_mm: f64,
    pub merge_mm: f64,
    pub min_mm: f64,
    pub min_pitch_mm: f64,
    /// A caudal-most segment whose bone lies more than this below the next segment's is
    /// dropped: the sacrum's plate is not far below L5's lamina.
    pub max_sacrum_drop_mm: f64,
    /// … and so is a caudal-most segment shorter than this with no bone between it and the
    /// next (a fragment the beam meets past the sacrum's edge).
    pub fragment_mm: f64,
    /// The pitch (mm) where the map shows none of its own, and the spacing (in pitches) above
    /// which windows were missed.
    pub prior_pitch_mm: f64,
    pub fill_above: f64,
    /// Spacings within this band of the prior (as fractions of it) are taken for one pitch.
    pub pitch_band: [f64; 2],
}

impl Default for LevelParams {
    fn default() -> Self {
        // Chosen on the 25 v2 training volumes against the anatomy's own windows
        // (`cargo run --release -p rl_policy --example level_truth -- train`).
        LevelParams {
            min_fraction: 0.25,
            envelope_mm: 6.0,
            deep_mm: 10.0,
            merge_mm: 3.0,
            min_mm: 4.0,
            min_pitch_mm: 18.0,
            max_sacrum_drop_mm: 35.0,
            fragment_mm: 10.0,
            prior_pitch_mm: 35.0,
            fill_above: 1.6,
            pitch_band: [0.8, 1.25],
        }
    }
}

impl LevelMap {
    /// The fractional window index of position `s` (mm): 0 at L5/S1, 1 at L4/L5, …, linear
    /// between window centres and extrapolated with the nearest pitch beyond them.
    pub fn window_index(&self, s: f64) -> f64 {
        let w = &self.windows_mm;
        if w.len() == 1 {
            return if s <= w[0] {
                (s - w[0]) / (w[0] - self.sacrum_top_mm).max(1.0)
            } else {
                (s - w[0]) / self.pitch_mm
            };
        }
        let i = w.windows(2).position(|p| s < p[1]).unwrap_or(w.len() - 2);
        let (a, b) = (w[i], w[i + 1]);
        i as f64 + (s - a) / (b - a)
    }

    /// The position (mm) of fractional window index `k` (the inverse of [`window_index`]).
    pub fn position(&self, k: f64) -> f64 {
        let w = &self.windows_mm;
        if w.len() == 1 {
            return w[0] + k.max(0.0) * self.pitch_mm;
        }
        let i = (k.floor().max(0.0) as usize).min(w.len() - 2);
        w[i] + (k - i as f64) * (w[i + 1] - w[i])
    }
}

/// How the coordinator counts levels after a search: a sagittal sweep through the probe's final
/// position, `from_mm` … `to_mm` along the spine in steps of `step_mm`, the map, and where
/// each view's goal lies on it (its fractional window index, from the training volumes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LevelPlan {
    pub from_mm: f64,
    pub to_mm: f64,
    pub step_mm: f64,
    /// The sweep stops once this long a stretch of it showed no bone (past the sacrum).
    pub stop_after_mm: f64,
    /// TSP ends on the midline, across the spine: the sweep runs this far to one side, over
    /// the laminae (PSL and PSAP sweep their own line).
    pub tsp_lateral_mm: f64,
    /// The sweeps that vote on the level: lines this far (mm) to either side of the probe's own
    /// (PSL, PSAP), and of the TSP line (−20 and −24 are the other side of the spine).
    pub lines_mm: [f64; 3],
    pub tsp_lines_mm: [f64; 4],
    /// Where each view's goal lies on the map (PSL, PSAP, TSP): the median fractional window
    /// index of the goal poses of the 25 v2 training volumes
    /// (`cargo run --release -p rl_policy --example level_probe -- train`).
    pub goal_index: [f64; 3],
    pub bone: BoneParams,
    pub levels: LevelParams,
}

impl Default for LevelPlan {
    fn default() -> Self {
        LevelPlan {
            from_mm: -250.0,
            to_mm: 60.0,
            step_mm: 4.0,
            stop_after_mm: 8.0,
            tsp_lateral_mm: 10.0,
            lines_mm: [-4.0, 0.0, 4.0],
            tsp_lines_mm: [-24.0, -20.0, 0.0, 4.0],
            goal_index: [2.0, 2.15, 2.2],
            bone: BoneParams::default(),
            levels: LevelParams::default(),
        }
    }
}

/// The sweep line of a search that ended at `pose` for `view`: its horizontal axis (cranial
/// positive), a point on it (world x, y in m) and the probe yaw along it (rad). PSL and PSAP
/// end sagittal (the array along the spine); TSP ends transverse, so its axis is the array's
/// normal, and the line is moved `tsp_lateral_mm` off the midline. `cranial` is the patient's
/// cranial direction (world x, y), which fixes the sign.
pub fn survey_line(
    view: scan_model::StdView,
    pose: &Pose,
    cranial: [f64; 2],
    plan: &LevelPlan,
) -> ([f64; 2], [f64; 2], f64) {
    let r = &pose.rotation.0;
    // The probe's y (array) and x axes, projected on the table.
    let (ya, xa) = ([r[0][1], r[1][1]], [r[0][0], r[1][0]]);
    let mut axis = if view == scan_model::StdView::Tsp { xa } else { ya };
    let n = axis[0].hypot(axis[1]).max(1e-12);
    axis = [axis[0] / n, axis[1] / n];
    if axis[0] * cranial[0] + axis[1] * cranial[1] < 0.0 {
        axis = [-axis[0], -axis[1]];
    }
    let off = if view == scan_model::StdView::Tsp { plan.tsp_lateral_mm * 1e-3 } else { 0.0 };
    let origin = [pose.translation[0] + off * axis[1], pose.translation[1] - off * axis[0]];
    let yaw = (-axis[0]).atan2(axis[1]);
    (axis, origin, yaw)
}

/// Sweeps the line and maps the levels. `image_at(x, y, yaw)` places the probe upright on the
/// skin there (world m, rad) and returns its pose and a `width × height` image.
pub fn survey(
    axis: [f64; 2],
    origin: [f64; 2],
    yaw: f64,
    plan: &LevelPlan,
    (width, height, pixel_m): (usize, usize, f64),
    mut image_at: impl FnMut(f64, f64, f64) -> (Pose, Vec<u8>),
) -> Result<(Survey, LevelMap), LevelError> {
    let mut sv = Survey::new(axis, origin)?;
    // Cranial to caudal, as a sonographer slides down to the sacrum, and on only until the
    // images have shown no bone for `stop_after_mm`: past the sacrum the probe tilts over the
    // buttocks and its images would blur the sacrum's edge.
    let n = ((plan.to_mm - plan.from_mm) / plan.step_mm).floor().max(0.0) as usize;
    let (mut seen_bone, mut empty_mm) = (false, 0.0);
    for k in 0..=n {
        let s = (plan.to_mm - k as f64 * plan.step_mm) * 1e-3;
        let (pose, img) = image_at(origin[0] + s * axis[0], origin[1] + s * axis[1], yaw);
        // An image of the wrong size is left out (as a frame that did not arrive).
        let Ok(rows) = bone_rows(&img, width, height, pixel_m, &plan.bone) else { continue };
        let bone = rows.iter().filter(|r| r.is_some()).count();
        if bone * 20 >= width {
            seen_bone = true;
            empty_mm = 0.0;
        } else if seen_bone {
            empty_mm += plan.step_mm;
            if empty_mm >= plan.stop_after_mm {
                break;
            }
        }
        sv.add_rows(&pose, &rows, height, pixel_m);
    }
    let map = sv.levels(&plan.levels)?;
    Ok((sv, map))
}

/// How many levels (cranial positive) a probe at `along_mm` is from the goal's, and the move
/// (mm along the axis) that takes it there.
pub fn levels_off(map: &LevelMap, along_mm: f64, goal_index: f64) -> (i64, f64) {
    let k = map.window_index(along_mm);
    let n = (k - goal_index).round();
    (n as i64, map.position(k - n) - map.position(k))
}

/// The vote of the sweeps (see [`LevelPlan`]) on where a search that ended at `pose` is.
#[derive(Debug, Clone, PartialEq)]
pub struct LevelCount {
    /// Levels from the goal's (cranial positive), by majority; 0 when the probe is there or
    /// no count other than 0 has a majority.
    pub levels_off: i64,
    /// The move that takes the probe to the goal's level (world x, y, m).
    pub shift_m: [f64; 2],
    /// Each sweep's count (None where its map failed).
    pub votes: Vec<Option<i64>>,
    /// The move (world x, y, m) to the goal's place within its level, not only its level: the
    /// level move above plus the correction of the probe's phase between windows towards the
    /// goal's fractional index, on the probe's own line (the median of the others where that
    /// line gave no map).
    pub placed_shift_m: [f64; 2],
}

/// Counts the levels around a search's end and votes: each sweep line maps the levels and
/// says how many the probe is off; a count other than 0 needs more than half of the lines,
/// and its median move is the correction. `image_at` as in [`survey`]. Errors when no sweep gave a map.
pub fn count_levels(
    view: scan_model::StdView,
    pose: &Pose,
    cranial: [f64; 2],
    plan: &LevelPlan,
    imaging: (usize, usize, f64),
    mut image_at: impl FnMut(f64, f64, f64) -> (Pose, Vec<u8>),
) -> Result<LevelCount, LevelError> {
    let (axis, origin, yaw) = survey_line(view, pose, cranial, plan);
    let vi = scan_model::StdView::ALL.iter().position(|v| *v == view).unwrap_or(0);
    let lines: &[f64] = if view == scan_model::StdView::Tsp { &plan.tsp_lines_mm } else { &plan.lines_mm };
    let mut votes = vec![];
    let mut moves: Vec<(i64, f64)> = vec![];
    // Per line: its offset, its fractional window index at the probe and its map.
    let mut placed: Vec<(f64, f64, LevelMap)> = vec![];
    let mut last_err = LevelError::NoSacrum;
    for &off in lines {
        let o = [origin[0] + off * 1e-3 * axis[1], origin[1] - off * 1e-3 * axis[0]];
        match survey(axis, o, yaw, plan, imaging, &mut image_at) {
            Ok((sv, map)) => {
                let along = sv.along_mm(pose.translation[0], pose.translation[1]);
                let (n, shift) = levels_off(&map, along, plan.goal_index[vi]);
                votes.push(Some(n));
                moves.push((n, shift));
                placed.push((off, map.window_index(along), map));
            }
            Err(e) => {
                votes.push(None);
                last_err = e;
            }
        }
    }
    let mut tally = std::collections::BTreeMap::<i64, usize>::new();
    for (n, _) in &moves {
        *tally.entry(*n).or_default() += 1;
    }
    let (&best, &count) = tally.iter().max_by_key(|(n, c)| (**c, -n.abs())).ok_or(last_err)?;
    // A move needs more than half of all the lines: a wrong count moves a probe that was right.
    let n = if count * 2 > lines.len() { best } else { 0 };
    let mut shifts: Vec<f64> = moves.iter().filter(|m| m.0 == n).map(|m| m.1).collect();
    shifts.sort_by(f64::total_cmp);
    let s = if n == 0 { 0.0 } else { shifts[shifts.len() / 2] * 1e-3 };
    // Each line's goal place is the goal's index at the level that line sees the probe at,
    // less the vote's move: where the vote moves, to the goal; where it does not, the goal's
    // place within the level the line sees. The probe's own line decides where it has a map:
    // `goal_index` was calibrated on it (the lines beside it see the windows a little shifted).
    let g = plan.goal_index[vi];
    let fine = |(_, k, map): &(f64, f64, LevelMap)| map.position(g + (k - g).round() - n as f64) - map.position(*k);
    let f = match placed.iter().find(|p| p.0 == 0.0) {
        Some(own) => fine(own),
        None => {
            let mut all: Vec<f64> = placed.iter().map(fine).collect();
            all.sort_by(f64::total_cmp);
            all[all.len() / 2]
        }
    } * 1e-3;
    Ok(LevelCount {
        levels_off: n,
        shift_m: [s * axis[0], s * axis[1]],
        votes,
        placed_shift_m: [f * axis[0], f * axis[1]],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_images::{PX, W, image_over, probe};
    use scan_model::StdView;

    /// A spine drawn along world +y (mm): the sacrum [−120, −80] at 40 mm depth, then laminae
    /// of 25 mm (sloping 38 → 46 mm, deeper cranially) and windows of 10 mm through which the
    /// beam meets bone at 55 mm; a pitch of 35 mm. Far caudal (y < −215) a bone the sweep
    /// must not reach (the pelvis past the sacrum, seen by a tilted probe).
    fn depth_mm(y: f64) -> Option<f64> {
        if y < -215.0 {
            return Some(30.0);
        }
        if y < -120.0 {
            return None;
        }
        if y < -80.0 {
            return Some(40.0);
        }
        let t = (y + 80.0).rem_euclid(35.0);
        if t < 10.0 { Some(55.0) } else { Some(38.0 + 8.0 * (t - 10.0) / 25.0) }
    }

    /// Window centres of [`depth_mm`]: L5/S1, L4/L5, …
    fn true_windows() -> Vec<f64> {
        (0..5).map(|k| -75.0 + 35.0 * k as f64).collect()
    }

    /// The image of an upright sagittal probe over [`depth_mm`].
    fn image(p: &Pose) -> Vec<u8> {
        image_over(p, |_, y| depth_mm(y))
    }

    fn image_at(x: f64, y: f64, yaw: f64) -> (Pose, Vec<u8>) {
        let p = probe(x, y, yaw);
        (p, image(&p))
    }

    #[test]
    fn bone_rows_find_the_echo_above_its_shadow() {
        let p = probe(0.0, 0.0, 0.0);
        let img = image(&p);
        let rows = bone_rows(&img, W, W, PX, &BoneParams::default()).unwrap();
        for (c, r) in rows.iter().enumerate() {
            let y = (c as f64 - 74.5) * 0.5;
            let want = depth_mm(y).map(|d| (d / 0.5) as usize);
            assert_eq!(*r, want, "column {c} (y {y} mm)");
        }
        // Tissue alone has no bone.
        let flat: Vec<u8> = (0..W * W).map(|i| 70 + (i % 41) as u8).collect();
        assert!(bone_rows(&flat, W, W, PX, &BoneParams::default()).unwrap().iter().all(|r| r.is_none()));
    }

    #[test]
    fn the_survey_finds_the_sacrum_and_each_window() {
        let plan = LevelPlan::default();
        let (sv, map) = survey([0.0, 1.0], [0.0, 0.0], 0.0, &plan, (W, W, PX), image_at).unwrap();
        assert!((map.sacrum_top_mm + 80.0).abs() <= 2.0, "{map:?}");
        let want = true_windows();
        // The sweep reaches 60 mm + half an image cranially: the first four windows.
        assert!(map.windows_mm.len() >= 4, "{map:?}");
        for (k, (got, want)) in map.windows_mm.iter().zip(&want).enumerate() {
            assert!((got - want).abs() <= 2.5, "window {k}: {got} mm, truth {want} mm");
            assert!((map.window_index(*want) - k as f64).abs() < 0.1);
            assert!((map.position(k as f64) - got).abs() < 1e-9);
        }
        // It stopped past the sacrum: the pelvis beyond was never imaged.
        assert!(sv.profile().first().unwrap().0 > -215.0, "{:?}", sv.profile().first());
    }

    #[test]
    fn a_probe_one_level_off_is_moved_by_one_pitch() {
        let plan = LevelPlan::default();
        // The PSL goal: the L3/L4 window, index 2.
        let goal_y = true_windows()[2];
        for (dy, off) in [(0.0, 0), (35.0, 1), (-35.0, -1), (70.0, 2)] {
            let p = probe(0.01, (goal_y + dy) / 1000.0, 0.0);
            let c = count_levels(StdView::Psl, &p, [0.0, 1.0], &plan, (W, W, PX), image_at).unwrap();
            assert_eq!(c.levels_off, off, "{dy} mm from the goal: {c:?}");
            assert_eq!(c.votes, vec![Some(off); 3]);
            assert!((c.shift_m[1] * 1000.0 + dy).abs() <= 3.0 && c.shift_m[0].abs() < 1e-9, "{c:?}");
        }
        // The cranial direction only fixes the sign: a probe facing caudally counts the same.
        let p = probe(0.01, (goal_y + 35.0) / 1000.0, std::f64::consts::PI);
        assert_eq!(count_levels(StdView::Psl, &p, [0.0, 1.0], &plan, (W, W, PX), image_at).unwrap().levels_off, 1);
    }

    /// The placed move takes the probe to the goal's own place, whole levels and the phase
    /// between windows together: from within a level (where the count says 0) as from one
    /// or two levels off, to within the sweep's step of the goal (index 2: window L3/L4).
    #[test]
    fn the_placed_move_ends_at_the_goals_place_within_its_level() {
        let plan = LevelPlan::default();
        let goal_y = true_windows()[2];
        for dy in [0.0, 9.0, -11.0, 15.0, 35.0 + 8.0, -35.0 - 6.0, 70.0 - 12.0] {
            let p = probe(0.01, (goal_y + dy) / 1000.0, 0.0);
            let c = count_levels(StdView::Psl, &p, [0.0, 1.0], &plan, (W, W, PX), image_at).unwrap();
            let end = goal_y + dy + c.placed_shift_m[1] * 1000.0;
            assert!((end - goal_y).abs() <= 3.0 && c.placed_shift_m[0].abs() < 1e-9, "{dy} mm: ends {end:.1}, {c:?}");
            // Within a level the count does not move; the placement does.
            if dy.abs() < 17.5 {
                assert_eq!(c.shift_m, [0.0, 0.0], "{dy} mm");
            }
        }
    }

    #[test]
    fn tsp_sweeps_along_the_array_normal_beside_the_midline() {
        let plan = LevelPlan::default();
        // A transverse probe: its array across the spine (yaw −90°), its x axis cranial.
        let p = probe(0.0, 0.0, -std::f64::consts::FRAC_PI_2);
        let (axis, origin, yaw) = survey_line(StdView::Tsp, &p, [0.0, 1.0], &plan);
        assert!((axis[0]).abs() < 1e-12 && (axis[1] - 1.0).abs() < 1e-12, "{axis:?}");
        assert!((origin[0].abs() - 0.010).abs() < 1e-12 && origin[1].abs() < 1e-12, "{origin:?}");
        assert!(yaw.abs() < 1e-12);
        let c = count_levels(
            StdView::Tsp,
            &probe(0.0, 0.031, -std::f64::consts::FRAC_PI_2),
            [0.0, 1.0],
            &plan,
            (W, W, PX),
            image_at,
        )
        .unwrap();
        // TSP's goal index is 2.2: a probe over the L2/L3 window (index 3) is one level up.
        assert_eq!(c.levels_off, 1, "{c:?}");
    }

    /// [`depth_mm`] with two faults of real sweeps: the L3/L4 window shows bone at the
    /// laminae's depth (as over a facet column), and a short bone fragment lies at
    /// `fragment_mm` depth just caudal to the sacrum, with nothing between them.
    fn hard_image_at(fragment_mm: f64, x: f64, y: f64, yaw: f64) -> (Pose, Vec<u8>) {
        let p = probe(x, y, yaw);
        let img = image_over(&p, |_, y| match y {
            y if (-10.0..0.0).contains(&y) => Some(45.0),
            y if (-136.0..-128.0).contains(&y) => Some(fragment_mm),
            y => depth_mm(y),
        });
        (p, img)
    }

    #[test]
    fn a_missed_window_is_put_back_and_a_fragment_is_not_the_sacrum() {
        // A fragment 20 mm deeper than the sacrum (the drop rule, at 15 mm here, as the image
        // is too shallow for the default's 35), and one as deep as the sacrum (the short-piece rule).
        let mut deep = LevelPlan::default();
        (deep.levels.max_sacrum_drop_mm, deep.levels.fragment_mm) = (15.0, 0.0);
        for (depth, plan) in [(60.0, deep), (40.0, LevelPlan::default())] {
            let at = |x, y, yaw| hard_image_at(depth, x, y, yaw);
            let (_, map) = survey([0.0, 1.0], [0.0, 0.0], 0.0, &plan, (W, W, PX), at).unwrap();
            assert!((map.sacrum_top_mm + 80.0).abs() <= 2.0, "fragment at {depth} mm: {map:?}");
            assert!((map.pitch_mm - 35.0).abs() <= 2.0, "{map:?}");
            assert!(map.windows_mm.len() >= 4, "{map:?}");
            for (k, (got, want)) in map.windows_mm.iter().zip(&true_windows()).enumerate() {
                assert!((got - want).abs() <= 3.0, "window {k}: {got} mm, truth {want} mm ({map:?})");
            }
            // Without the rules the count is off: the fragment is taken for the sacrum (one
            // window too many caudally) and L3/L4 is missing (one too few above it).
            let mut raw = plan;
            raw.levels.max_sacrum_drop_mm = f64::INFINITY;
            raw.levels.fragment_mm = 0.0;
            raw.levels.fill_above = f64::INFINITY;
            let (_, raw) = survey([0.0, 1.0], [0.0, 0.0], 0.0, &raw, (W, W, PX), at).unwrap();
            assert!(raw.sacrum_top_mm < -125.0, "fragment at {depth} mm: {raw:?}");
            assert!(!raw.windows_mm.iter().any(|w| (w + 5.0).abs() <= 3.0), "{raw:?}");
        }
    }

    #[test]
    fn one_window_extrapolates_with_the_pitch() {
        let map = LevelMap { sacrum_top_mm: -80.0, windows_mm: vec![-75.0], segments: vec![], pitch_mm: 35.0 };
        assert!((map.window_index(-5.0) - 2.0).abs() < 1e-12);
        assert!((map.position(2.0) + 5.0).abs() < 1e-12);
        assert!(map.window_index(-78.0) < 0.0 && map.position(0.0) == -75.0);
    }

    #[test]
    fn bad_input_is_a_clear_error() {
        let plan = LevelPlan::default();
        assert_eq!(Survey::new([0.0, 0.0], [0.0, 0.0]).unwrap_err(), LevelError::BadAxis);
        assert_eq!(Survey::new([f64::NAN, 1.0], [0.0, 0.0]).unwrap_err(), LevelError::BadAxis);
        assert!(matches!(
            bone_rows(&[0; 10], W, W, PX, &BoneParams::default()),
            Err(LevelError::Image { len: 10, .. })
        ));
        assert!(bone_rows(&vec![0; W * W], W, W, f64::NAN, &BoneParams::default()).is_err());
        // Images of the wrong size are left out; none left: no sacrum, no panic.
        let short = |x: f64, y: f64, yaw: f64| (probe(x, y, yaw), vec![0u8; 100]);
        assert_eq!(survey([0.0, 1.0], [0.0, 0.0], 0.0, &plan, (W, W, PX), short).unwrap_err(), LevelError::NoSacrum);
        // No bone at all, and a NaN pose: an error, not a move.
        let tissue = |x: f64, y: f64, yaw: f64| (probe(x, y, yaw), (0..W * W).map(|i| 70 + (i % 41) as u8).collect());
        assert!(count_levels(StdView::Psl, &probe(0.0, 0.0, 0.0), [0.0, 1.0], &plan, (W, W, PX), tissue).is_err());
        let mut nan = probe(0.0, 0.0, 0.0);
        nan.rotation.0[0][1] = f64::NAN;
        assert_eq!(
            count_levels(StdView::Psl, &nan, [0.0, 1.0], &plan, (W, W, PX), image_at).unwrap_err(),
            LevelError::BadAxis
        );
        // One window only: no level count either way.
        let one = |x: f64, y: f64, yaw: f64| {
            let p = probe(x, y, yaw);
            let img =
                if p.translation[1] < -0.05 { image(&p) } else { (0..W * W).map(|i| 70 + (i % 41) as u8).collect() };
            (p, img)
        };
        let _ = survey([0.0, 1.0], [0.0, 0.0], 0.0, &plan, (W, W, PX), one);
    }
}
