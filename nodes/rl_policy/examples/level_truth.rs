//! Where the level count (`coordinator::levels`) goes wrong, against the anatomy's truth: for
//! each view's goal and each of its sweep lines, the windows the map found beside the true
//! interlaminar windows (T12/L1 … L5/S1, from the v2 body) along the same axis.
//!
//! `cargo run --release -p rl_policy --example level_truth -- [train|inter|…] [VERBOSE]`
//! A found window matches a true one within 8 mm. Per line it counts: the L5/S1 window found
//! (the count's anchor), true windows missed, windows found where there is none.
use coordinator::levels::{LevelMap, LevelPlan, survey, survey_line};
use sim_probe::benchmark::Split;

mod levels_common;
use sim_probe::{ImagingParams, Slicer, StdView};

fn main() {
    let split: Split = std::env::args().nth(1).unwrap_or("train".into()).parse().expect("a split");
    let verbose = std::env::args().nth(2).is_some();
    let params = ImagingParams::default();
    let plan = plan_from_env();
    let imaging = (params.width, params.height, params.pixel_m);
    // Per view: lines, anchor found, true windows in the sweep, missed, spurious, index right.
    let mut tally = [[0usize; 6]; 3];
    let mut errs: [std::collections::BTreeMap<i64, usize>; 3] = Default::default();
    for pt in levels_common::patients(split) {
        let (spec, ph) = (&pt.spec, &pt.ph);
        let slicer = Slicer::new(&ph.volume);
        let image_at = pt.imager(&slicer, &params);
        let body = ph.body.as_ref().expect("a v2 patient");
        for (vi, view) in StdView::ALL.into_iter().enumerate() {
            let goal = ph.view(view);
            let side = pt.goal_side(view);
            let (axis, origin, yaw) = survey_line(view, &goal, [0.0, 1.0], &plan);
            let lines: &[f64] = if view == StdView::Tsp { &plan.tsp_lines_mm } else { &plan.lines_mm };
            for &off in lines {
                let o = [origin[0] + off * 1e-3 * axis[1], origin[1] - off * 1e-3 * axis[0]];
                let Ok((sv, map)) = survey(axis, o, yaw, &plan, imaging, image_at) else {
                    tally[vi][0] += 1;
                    continue;
                };
                // The true windows along this axis: the PSL sites (over the window below each
                // level), caudal first (L5/S1 … T12/L1); TSP's lines lie on its side `off`.
                let sd = if view == StdView::Tsp { if off < -12.0 { -1.0 } else { 1.0 } } else { side };
                let truth: Vec<f64> = (0..=5u8)
                    .rev()
                    .map(|l| {
                        let (x, y, _) = sim_probe::v2::view_site(body, StdView::Psl, l, sd);
                        sv.along_mm(x / 1000.0, y / 1000.0)
                    })
                    .collect();
                let prof = sv.profile();
                let (lo, hi) = (prof.first().map_or(f64::MIN, |p| p.0), prof.last().map_or(f64::MAX, |p| p.0));
                let inside: Vec<f64> = truth.iter().copied().filter(|&t| t >= lo && t <= hi).collect();
                let hit = |t: f64| map.windows_mm.iter().any(|w| (w - t).abs() <= 8.0);
                let anchor = hit(truth[0]);
                let missed = inside.iter().filter(|&&t| !hit(t)).count();
                let spurious = map.windows_mm.iter().filter(|w| !truth.iter().any(|t| (*w - t).abs() <= 8.0)).count();
                let g = sv.along_mm(goal.translation[0], goal.translation[1]);
                let err = (map.window_index(g) - plan.goal_index[vi]).round() as i64;
                let right = err == 0;
                *errs[vi].entry(err).or_default() += 1;
                // Each true window's index on the map, less its true index (0 where right).
                let per: Vec<String> = truth
                    .iter()
                    .enumerate()
                    .take(4)
                    .map(|(k, &t)| format!("{:+.1}", map.window_index(t) - k as f64))
                    .collect();
                if std::env::var("GAPS").is_ok() {
                    dump_gaps(view, spec.subject, off, &map, &prof, &truth);
                }
                let t = &mut tally[vi];
                t[0] += 1;
                t[1] += anchor as usize;
                t[2] += inside.len();
                t[3] += missed;
                t[4] += spurious;
                t[5] += right as usize;
                if verbose {
                    let f = |v: &[f64]| v.iter().map(|x| format!("{x:.0}")).collect::<Vec<_>>().join(" ");
                    let segs: Vec<String> = map.segments.iter().map(|(a, b)| format!("{a:.0}…{b:.0}")).collect();
                    println!(
                        "s{} e{} {} {off:+}: segments [{}], found [{}], true [{}], true windows' index error [{}]{}",
                        spec.subject,
                        spec.session,
                        view.name(),
                        segs.join(" "),
                        f(&map.windows_mm),
                        f(&truth),
                        per.join(" "),
                        if right { "" } else { "  WRONG" }
                    );
                    if std::env::var("PROFILE").is_ok_and(|v| v == format!("{}{}{off}", spec.subject, view.name())) {
                        for (s, f, z) in &prof {
                            println!("  {s:.1} {f:.2} {z:.1}");
                        }
                    }
                }
            }
        }
    }
    println!("| view | lines | L5/S1 found | true windows swept | missed | found where none is | goal counted right |");
    println!("|---|---|---|---|---|---|---|");
    for (vi, view) in StdView::ALL.into_iter().enumerate() {
        let t = tally[vi];
        println!("| {} | {} | {} | {} | {} | {} | {} |", view.name(), t[0], t[1], t[2], t[3], t[4], t[5]);
    }
    for (vi, view) in StdView::ALL.into_iter().enumerate() {
        println!("{}: count error at the goal (levels: lines) {:?}", view.name(), errs[vi]);
    }
}

fn plan_from_env() -> LevelPlan {
    let mut plan = LevelPlan::default();
    // Knobs for trying thresholds without a rebuild.
    let knob = |k: &str, v: &mut f64| {
        if let Some(x) = std::env::var(k).ok().and_then(|x| x.parse::<f64>().ok()) {
            *v = x;
        }
    };
    let l = &mut plan.levels;
    knob("FRAC", &mut l.min_fraction);
    knob("DEEP", &mut l.deep_mm);
    knob("DROP", &mut l.max_sacrum_drop_mm);
    knob("FRAG", &mut l.fragment_mm);
    knob("FILL", &mut l.fill_above);
    knob("PITCH", &mut l.prior_pitch_mm);
    knob("BANDLO", &mut l.pitch_band[0]);
    knob("MINMM", &mut l.min_mm);
    knob("ENVW", &mut l.envelope_mm);
    plan
}

/// Every gap between found segments (stderr, `GAP view subject line k width centre nearest
/// true window, offset, bone fraction inside, depth below the rims, segment lengths, step`).
fn dump_gaps(view: StdView, subject: u32, off: f64, map: &LevelMap, prof: &[(f64, f64, f64)], truth: &[f64]) {
    // Width, centre and the nearest true window of each.
    for (k, w) in map.segments.windows(2).enumerate() {
        let c = 0.5 * (w[0].1 + w[1].0);
        let (j, d) = truth
            .iter()
            .enumerate()
            .map(|(j, t)| (j, c - t))
            .min_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
            .expect("6 windows");
        // Inside the gap: mean bone fraction, and the mean bone height relative to
        // the segments' bone on either side (mm; NaN where none).
        let inside: Vec<&(f64, f64, f64)> = prof.iter().filter(|p| p.0 > w[0].1 && p.0 < w[1].0).collect();
        let frac = inside.iter().map(|p| p.1).sum::<f64>() / inside.len().max(1) as f64;
        let edge = |a: f64, b: f64| {
            let v: Vec<f64> = prof.iter().filter(|p| p.0 > a && p.0 < b && p.2.is_finite()).map(|p| p.2).collect();
            v.iter().sum::<f64>() / v.len().max(1) as f64
        };
        let rim = 0.5 * (edge(w[0].1 - 4.0, w[0].1) + edge(w[1].0, w[1].0 + 4.0));
        let deep: Vec<f64> = inside.iter().filter(|p| p.2.is_finite()).map(|p| rim - p.2).collect();
        let drop = deep.iter().sum::<f64>() / deep.len().max(1) as f64;
        let len = |sg: (f64, f64)| sg.1 - sg.0;
        eprintln!(
            "GAP {} {} {off} {k} {:.1} {c:.1} {j} {d:.1} {frac:.2} {drop:.1} {:.1} {:.1} {:.1}",
            view.name(),
            subject,
            w[1].0 - w[0].1,
            len(w[0]),
            len(w[1]),
            edge(w[1].0, w[1].0 + 4.0) - edge(w[0].1 - 4.0, w[0].1)
        );
    }
}
