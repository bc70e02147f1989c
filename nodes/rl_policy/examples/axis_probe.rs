//! How well the spine's local direction (`coordinator::midline::find_axis`) is measured on v2
//! patients: at each view's goal, the probe turned by a search's typical yaw errors (0, ±4°,
//! ±8°), put on its view's line as the fine placement does, then the two lateral sweeps
//! cranial and caudal of it. Against the goal's own yaw (the vertebra's axis), the measured
//! direction's error, and the search's yaw left as it was.
//!
//! `cargo run --release -p rl_policy --example axis_probe -- [train|select|…] [half_span_mm] [half_width_mm] [columns_mm|all]`
//! (v2 volumes from `data/cache`, made there on first use).
use coordinator::midline::{AxisPlan, MidlinePlan, find_axis, find_midline};
use rl_policy::evaluate::{mean_std, median};
use sim_probe::benchmark::Split;
use sim_probe::{ImagingParams, Slicer, StdView};

mod levels_common;

const TURNS_DEG: [f64; 5] = [-8.0, -4.0, 0.0, 4.0, 8.0];

fn yaw_of(p: &sim_probe::Pose) -> f64 {
    let r = &p.rotation.0;
    (-r[0][1]).atan2(r[1][1])
}

fn wrap_deg(a: f64) -> f64 {
    (a + 180.0).rem_euclid(360.0) - 180.0
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let split: Split = args.get(1).cloned().unwrap_or("train".into()).parse().expect("a split");
    let mut plan = AxisPlan::default();
    if let Some(h) = args.get(2) {
        plan.half_span_mm = h.parse().expect("half span (mm)");
    }
    if let Some(w) = args.get(3) {
        plan.half_width_mm = w.parse().expect("half width (mm)");
    }
    if let Some(c) = args.get(4) {
        plan.columns_mm = c.parse().ok();
    }
    let params = ImagingParams::default();
    let ml = MidlinePlan { tolerance_mm: 0.0, ..MidlinePlan::default() };
    let imaging = (params.width, params.height, params.pixel_m);
    // Per view: measured − goal yaw (°), and the turned probe's own error, per case.
    let mut err: [Vec<f64>; 3] = Default::default();
    let mut kept: [Vec<f64>; 3] = Default::default();
    let mut fails = [0usize; 3];
    let mut n = 0;
    for pt in levels_common::patients(split) {
        n += 1;
        let slicer = Slicer::new(&pt.ph.volume);
        let image_at = pt.imager(&slicer, &params);
        for (vi, view) in StdView::ALL.into_iter().enumerate() {
            let goal = pt.ph.view(view);
            let gy = yaw_of(&goal);
            for t in TURNS_DEG {
                let p = pt.kin.upright(goal.translation[0], goal.translation[1], gy + t.to_radians());
                let mut at = p;
                if let Ok(f) = find_midline(view, &p, [0.0, 1.0], &ml, imaging, image_at) {
                    at = pt.kin.upright(p.translation[0] + f.shift_m[0], p.translation[1] + f.shift_m[1], yaw_of(&p));
                }
                kept[vi].push(t);
                match find_axis(view, &at, [0.0, 1.0], &ml, &plan, imaging, image_at) {
                    Ok(a) => {
                        let yaw = if view == StdView::Tsp { a.yaw - std::f64::consts::FRAC_PI_2 } else { a.yaw };
                        let e = wrap_deg((yaw - gy).to_degrees());
                        eprintln!(
                            "case subject {} session {} {} turned {t:+}°: error {e:+.2}° midlines {:.1} {:.1}",
                            pt.spec.subject,
                            pt.spec.session,
                            view.name(),
                            a.midlines_mm[0],
                            a.midlines_mm[1]
                        );
                        err[vi].push(e);
                    }
                    Err(e) => {
                        eprintln!("subject {} {} turned {t}°: {e}", pt.spec.subject, view.name());
                        fails[vi] += 1;
                    }
                }
            }
        }
        eprintln!("volume {n}: subject {} session {}", pt.spec.subject, pt.spec.session);
    }
    println!(
        "The spine's direction at the goals of {n} {split:?} volumes, the probe turned {TURNS_DEG:?}° \
         (`coordinator::midline::find_axis`, ±{} mm along, ±{} mm across):\n",
        plan.half_span_mm, plan.half_width_mm
    );
    println!(
        "| view | measured | measured − goal yaw: median (°) | SD | RMS | \\|·\\| > 3° | > 5° | not measured (the turn kept) | the turns: RMS |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let rms = |v: &[f64]| (v.iter().map(|e| e * e).sum::<f64>() / v.len().max(1) as f64).sqrt();
    for (vi, view) in StdView::ALL.into_iter().enumerate() {
        let (_, sd) = mean_std(&err[vi]);
        let over = |x: f64| err[vi].iter().filter(|e| e.abs() > x).count();
        println!(
            "| {} | {} | {:+.2} | {sd:.2} | {:.2} | {} | {} | {} of {} | {:.2} |",
            view.name(),
            err[vi].len(),
            median(err[vi].clone()),
            rms(&err[vi]),
            over(3.0),
            over(5.0),
            fails[vi],
            kept[vi].len(),
            rms(&kept[vi])
        );
    }
}
