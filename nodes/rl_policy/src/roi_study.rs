//! The ROI-selection study (DESIGN.md §5, paper III-C): along navigation episodes, how well
//! the confidence change Δc inside each of the 8 candidate ROIs tracks progress towards the
//! view. For each ROI, ρ = 0.5·ρ(R_nav, Δc) + 0.25·ρ(−d, Δc) + 0.25·ρ(−θ, Δc) (Pearson).
//! A ROI with ρ > 0 rewards moving towards the view with more confidence (PSL, PSAP); ρ < 0
//! means the view darkens the ROI (TSP: the spinous-process shadow), hence λ = −1 there.
//!
//! Episodes mix the supervised policy with random actions (probability `explore`) so that
//! steps go both towards and away from the view.

use crate::env::{EnvConfig, NavEnv, nav_reward};
use confidence_map::roi::{ROI_COUNT, roi_means};
use scan_model::Rng;
use serde::Serialize;
use sim_probe::{Action, Phantom, StdView};

/// Per-step samples: progress terms and Δc for every ROI.
#[derive(Debug, Default, Clone)]
pub struct Samples {
    pub r_nav: Vec<f64>,
    pub neg_d: Vec<f64>,
    pub neg_theta: Vec<f64>,
    pub dc: [Vec<f64>; ROI_COUNT],
}

/// The study's result for one view.
#[derive(Debug, Clone, Serialize)]
pub struct RoiRow {
    pub view: StdView,
    pub steps: usize,
    /// ρ(R_nav, Δc), ρ(−d, Δc), ρ(−θ, Δc) and the combined ρ, per ROI.
    pub rho_nav: [f64; ROI_COUNT],
    pub rho_d: [f64; ROI_COUNT],
    pub rho_theta: [f64; ROI_COUNT],
    pub rho: [f64; ROI_COUNT],
}

impl RoiRow {
    /// The ROI with the largest |ρ| and its sign (the λ it calls for).
    pub fn best(&self) -> (usize, f64) {
        let k = (0..ROI_COUNT)
            .filter(|&k| self.rho[k].is_finite())
            .max_by(|&a, &b| self.rho[a].abs().total_cmp(&self.rho[b].abs()))
            .unwrap_or(0);
        (k, self.rho[k].signum())
    }
}

/// Pearson correlation; NaN when either side is constant or the lengths differ.
pub fn pearson(x: &[f64], y: &[f64]) -> f64 {
    if x.len() != y.len() || x.len() < 2 {
        return f64::NAN;
    }
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    if sxx <= 0.0 || syy <= 0.0 {
        return f64::NAN;
    }
    sxy / (sxx * syy).sqrt()
}

/// Collects samples for `view` on `phantoms`: `episodes` episodes per volume from random
/// starts, exact confidence maps unless `downsample` > 1.
pub fn collect(
    phantoms: &[Phantom],
    view: StdView,
    episodes: usize,
    explore: f64,
    downsample: usize,
    seed: u64,
    mut progress: impl FnMut(),
) -> Result<Samples, crate::Error> {
    let cfg = EnvConfig { asr: true, stop_at_goal: false, confidence_downsample: downsample, ..Default::default() };
    let mut s = Samples::default();
    for (v, ph) in phantoms.iter().enumerate() {
        let mut env = NavEnv::new(ph, view, cfg)?;
        let mut rng = Rng::new(seed ^ (v as u64 * 104_729) ^ view as u64);
        for _ in 0..episodes {
            let start = env.random_start(&mut rng);
            env.reset_at(start);
            let mut c_prev = roi_means(env.confidence_map(), 150, 150);
            let (mut d_prev, mut t_prev) = env.pose().distance(&env.goal);
            loop {
                let (ds, ts) = env.step_sizes();
                let a = if rng.uniform() < explore {
                    Action::from_index((rng.next_u64() % 10) as usize).expect("0…9")
                } else {
                    env.supervised_action()
                };
                let (_, info) = env.step(a);
                let c = roi_means(env.confidence_map(), 150, 150);
                // Steps off the patient or against the tilt limit carry no Δc signal.
                if info.end != Some(crate::env::End::OutOfPatient) && !info.tilt_limited {
                    s.r_nav.push(nav_reward(d_prev, info.d, t_prev, info.theta, ds / 1000.0, ts.to_radians()));
                    s.neg_d.push(-info.d * 1000.0);
                    s.neg_theta.push(-info.theta.to_degrees());
                    for k in 0..ROI_COUNT {
                        s.dc[k].push(c[k] - c_prev[k]);
                    }
                }
                progress();
                c_prev = c;
                (d_prev, t_prev) = (info.d, info.theta);
                if info.end.is_some() {
                    break;
                }
            }
        }
    }
    Ok(s)
}

/// The correlations of one view's samples.
pub fn analyse(view: StdView, s: &Samples) -> RoiRow {
    let per = |x: &[f64]| std::array::from_fn(|k| pearson(x, &s.dc[k]));
    let (rho_nav, rho_d, rho_theta): ([f64; ROI_COUNT], [f64; ROI_COUNT], [f64; ROI_COUNT]) =
        (per(&s.r_nav), per(&s.neg_d), per(&s.neg_theta));
    let rho = std::array::from_fn(|k| 0.5 * rho_nav[k] + 0.25 * rho_d[k] + 0.25 * rho_theta[k]);
    RoiRow { view, steps: s.r_nav.len(), rho_nav, rho_d, rho_theta, rho }
}

/// Markdown: one row per view, ρ per ROI, the best ROI and the design's choice.
pub fn markdown(rows: &[RoiRow]) -> String {
    let rois = confidence_map::roi::candidate_rois(150);
    let mut out = String::from("| view | steps |");
    for (k, r) in rois.iter().enumerate() {
        out += &format!(" ROI {k} ({}×{} @{}) |", r.width, r.height, r.top);
    }
    out += " best (sign) | design |\n|---|---|";
    out += &"---|".repeat(ROI_COUNT + 2);
    out += "\n";
    for row in rows {
        out += &format!("| {} | {} |", row.view.name(), row.steps);
        let (best, sign) = row.best();
        for k in 0..ROI_COUNT {
            let cell = format!("{:+.3}", row.rho[k]);
            out += &if k == best { format!(" **{cell}** |") } else { format!(" {cell} |") };
        }
        let (roi, lambda) = crate::env::view_roi(row.view);
        out += &format!(" {best} ({}) | {roi} (λ = {lambda:+}) |\n", if sign < 0.0 { "−" } else { "+" });
    }
    out
}

/// A bar chart PNG: one panel per view (1–3 red dots: PSL, PSAP, TSP), 8 bars (ρ per ROI, up
/// = positive, zero line in the middle, best bar dark), all scaled to the largest |ρ|.
pub fn plot(path: &std::path::Path, rows: &[RoiRow]) -> std::io::Result<()> {
    const W: usize = 480;
    const H: usize = 200;
    let mut img = vec![255u8; W * H * rows.len().max(1) * 3];
    let mut set = |x: usize, y: usize, c: [u8; 3]| {
        let i = (y * W + x) * 3;
        img[i..i + 3].copy_from_slice(&c);
    };
    for (p, row) in rows.iter().enumerate() {
        let top = p * H;
        let mid = top + H / 2;
        for x in 0..W {
            set(x, top, [0, 0, 0]);
            set(x, top + H - 1, [0, 0, 0]);
            set(x, mid, [120, 120, 120]);
        }
        let (best, _) = row.best();
        let slot = W / ROI_COUNT;
        let full = rows.iter().flat_map(|r| r.rho).filter(|v| v.is_finite()).fold(1e-9_f64, |m, v| m.max(v.abs()));
        for k in 0..ROI_COUNT {
            let v = row.rho[k];
            if !v.is_finite() {
                continue;
            }
            let len = ((v.abs() / full).min(1.0) * (H / 2 - 4) as f64) as usize;
            let colour = if k == best { [30, 60, 160] } else { [150, 170, 220] };
            for x in k * slot + 8..(k + 1) * slot - 8 {
                for d in 0..len {
                    set(x, if v >= 0.0 { mid - d } else { mid + d }, colour);
                }
            }
        }
        // View marker: 1–3 dots in the top-left corner (PSL, PSAP, TSP).
        for n in 0..=(row.view as usize) {
            for dy in 4..9 {
                for dx in 4..9 {
                    set(dx + n * 8, top + dy, [200, 40, 40]);
                }
            }
        }
    }
    let file = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut enc = png::Encoder::new(file, W as u32, (H * rows.len().max(1)) as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header().map_err(std::io::Error::other)?.write_image_data(&img).map_err(std::io::Error::other)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pearson_by_hand() {
        // y = 2x + 1: ρ = 1; y = −x: ρ = −1; constant: NaN.
        let x = [1.0, 2.0, 3.0, 4.0];
        assert!((pearson(&x, &[3.0, 5.0, 7.0, 9.0]) - 1.0).abs() < 1e-12);
        assert!((pearson(&x, &[-1.0, -2.0, -3.0, -4.0]) + 1.0).abs() < 1e-12);
        assert!(pearson(&x, &[2.0; 4]).is_nan());
        assert!(pearson(&x, &[1.0]).is_nan());
        // x = (1,2,3), y = (1,3,2): cov = 0.5·2/… → ρ = 0.5 exactly.
        assert!((pearson(&[1.0, 2.0, 3.0], &[1.0, 3.0, 2.0]) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn combined_rho_weights_and_best_sign() {
        let mut s = Samples::default();
        // Δc of ROI 3 rises with progress, ROI 5 falls with it, the rest are noise-free constant
        // except ROI 0 which is uncorrelated.
        let mut rng = Rng::new(3);
        for i in 0..200 {
            let p = (i as f64 * 0.37).sin();
            s.r_nav.push(p);
            s.neg_d.push(p);
            s.neg_theta.push(p);
            for k in 0..ROI_COUNT {
                s.dc[k].push(match k {
                    3 => 0.01 * p,
                    5 => -0.02 * p + 0.001 * (rng.uniform() - 0.5),
                    _ => rng.uniform() - 0.5,
                });
            }
        }
        let row = analyse(StdView::Tsp, &s);
        assert!((row.rho[3] - 1.0).abs() < 1e-9);
        assert!((row.rho_nav[3] - 1.0).abs() < 1e-9 && row.rho[5] < -0.99);
        assert_eq!(row.best(), (3, 1.0));
        assert!(row.rho[0].abs() < 0.3);
        let md = markdown(&[row]);
        assert!(md.contains("**+1.000**") && md.contains("| TSP | 200 |"), "{md}");
    }
}
