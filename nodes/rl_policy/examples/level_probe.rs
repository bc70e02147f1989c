//! How well the coordinator's level count (`coordinator::levels`) works on v2 patients: for
//! each view's goal pose, the sweeps' vote must say "0 levels off"; and where does each goal
//! lie on the map (the `goal_index` calibration, from the training volumes)?
//!
//! `cargo run --release -p rl_policy --example level_probe -- [train|intra|inter|select|population]`
//! (v2 volumes from `data/cache`, made there on first use). For trying thresholds without a
//! rebuild: DEEP, ENVW (the map's `deep_mm`, `envelope_mm`); `level_truth` has more knobs and
//! compares each sweep with the anatomy's own windows.
use coordinator::levels::{LevelPlan, count_levels, survey, survey_line};
use sim_probe::benchmark::Split;

mod levels_common;
use sim_probe::{ImagingParams, Slicer, StdView};

fn main() {
    let split: Split = std::env::args().nth(1).unwrap_or("train".into()).parse().expect("a split");
    let params = ImagingParams::default();
    let mut plan = LevelPlan::default();
    if let Some(v) = std::env::var("DEEP").ok().and_then(|v| v.parse().ok()) {
        plan.levels.deep_mm = v;
    }
    if let Some(v) = std::env::var("ENVW").ok().and_then(|v| v.parse().ok()) {
        plan.levels.envelope_mm = v;
    }
    let imaging = (params.width, params.height, params.pixel_m);
    let mut idx: [Vec<f64>; 3] = Default::default();
    let mut right = [0; 3];
    // At the view one level caudal / cranial (the look-alikes): counted −1 / +1?
    let mut right_off = [0; 3];
    let mut total = 0;
    println!("| volume | PSL votes | PSAP votes | TSP votes |\n|---|---|---|---|");
    for pt in levels_common::patients(split) {
        let (spec, ph, kin) = (&pt.spec, &pt.ph, &pt.kin);
        let slicer = Slicer::new(&ph.volume);
        let image_at = pt.imager(&slicer, &params);
        total += 1;
        let mut line = format!("| subject {} session {} |", spec.subject, spec.session);
        for (vi, view) in StdView::ALL.into_iter().enumerate() {
            let goal = ph.view(view);
            // The calibration: the goal's index on the map of its own line.
            let (axis, origin, yaw) = survey_line(view, &goal, [0.0, 1.0], &plan);
            if let Ok((sv, map)) = survey(axis, origin, yaw, &plan, imaging, image_at) {
                idx[vi].push(map.window_index(sv.along_mm(goal.translation[0], goal.translation[1])));
            }
            let body = ph.body.as_ref().expect("a v2 patient");
            let side = pt.goal_side(view);
            for (dl, want) in [(1i8, -1i64), (-1, 1)] {
                let p = sim_probe::v2::view_pose(body, kin, view, (spec.target_level as i8 + dl) as u8, side);
                if count_levels(view, &p, [0.0, 1.0], &plan, imaging, image_at).is_ok_and(|c| c.levels_off == want) {
                    right_off[vi] += 1;
                }
            }
            match count_levels(view, &goal, [0.0, 1.0], &plan, imaging, image_at) {
                Ok(c) => {
                    right[vi] += (c.levels_off == 0) as usize;
                    let v: Vec<String> = c.votes.iter().map(|v| v.map_or("–".into(), |n| format!("{n:+}"))).collect();
                    line += &format!(" {} → {:+} |", v.join(" "), c.levels_off);
                }
                Err(e) => line += &format!(" {e} |"),
            }
        }
        println!("{line}");
    }
    println!();
    for (vi, view) in StdView::ALL.into_iter().enumerate() {
        let mut v = idx[vi].clone();
        v.sort_by(f64::total_cmp);
        let med = v.get(v.len() / 2).copied().unwrap_or(f64::NAN);
        println!(
            "{}: counted right at the goal {}/{total}, one level off {}/{}; the goal's window index: median {med:.2}",
            view.name(),
            right[vi],
            right_off[vi],
            2 * total
        );
    }
}
