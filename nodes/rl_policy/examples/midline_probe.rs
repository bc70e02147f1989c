//! How well the coordinator's midline sweep (`coordinator::midline`) works on v2 patients: at
//! each view's goal, where does the sweep put the midline against the anatomy's own (the TSP
//! goal's line), where does the goal lie from it (the `goal_lateral_mm` calibration, from the
//! training volumes), and from the goal moved across the spine, does the fix bring the probe
//! back onto the view's line?
//!
//! `cargo run --release -p rl_policy --example midline_probe -- [train|intra|inter|select|population]`
//! (v2 volumes from `data/cache`, made there on first use).
use coordinator::midline::{MidlinePlan, find_midline};
use rl_policy::evaluate::{mean_std, median};
use sim_probe::benchmark::Split;
use sim_probe::{ImagingParams, Slicer, StdView};

mod levels_common;

/// Lateral displacements (mm) of the goal the fix must undo, or leave alone within tolerance.
const MOVES: [f64; 10] = [-60.0, -40.0, -30.0, -20.0, -10.0, 10.0, 20.0, 30.0, 40.0, 60.0];

fn main() {
    let split: Split = std::env::args().nth(1).unwrap_or("train".into()).parse().expect("a split");
    let params = ImagingParams::default();
    let plan = MidlinePlan::default();
    let imaging = (params.width, params.height, params.pixel_m);
    // Per view: the goal's offset from the found midline, the sweep's error, the moved
    // probes put back, those tried, and the sweeps that found no midline.
    let (mut goal_from_mid, mut err): ([Vec<f64>; 3], [Vec<f64>; 3]) = Default::default();
    let (mut back, mut tried, mut fails) = ([0usize; 3], [0usize; 3], [0usize; 3]);
    let mut n = 0;
    for pt in levels_common::patients(split) {
        n += 1;
        let slicer = Slicer::new(&pt.ph.volume);
        let image_at = pt.imager(&slicer, &params);
        let tsp = pt.ph.view(StdView::Tsp);
        for (vi, view) in StdView::ALL.into_iter().enumerate() {
            let goal = pt.ph.view(view);
            let side = pt.goal_side(view);
            // The anatomy's midline at the goal: the TSP goal's line (lateral, mm, left +).
            let (truth, _) = pt.ph.to_anatomy(
                (tsp.translation[0] - goal.translation[0]) * 1e3,
                (tsp.translation[1] - goal.translation[1]) * 1e3,
            );
            match find_midline(view, &goal, [0.0, 1.0], &plan, imaging, image_at) {
                Ok(f) => {
                    goal_from_mid[vi].push(-f.midline_mm * side);
                    err[vi].push(f.midline_mm - truth);
                }
                Err(e) => {
                    eprintln!("subject {} {}: {e}", pt.spec.subject, view.name());
                    fails[vi] += 1;
                }
            }
            for m in MOVES {
                let (dx, dy) = pt.ph.from_anatomy(m, 0.0);
                let mut p = goal;
                p.translation[0] += dx / 1e3;
                p.translation[1] += dy / 1e3;
                let p = pt.kin.on_skin(&p);
                tried[vi] += 1;
                if let Ok(f) = find_midline(view, &p, [0.0, 1.0], &plan, imaging, image_at) {
                    let q = [p.translation[0] + f.shift_m[0], p.translation[1] + f.shift_m[1]];
                    let (lat, _) =
                        pt.ph.to_anatomy((q[0] - goal.translation[0]) * 1e3, (q[1] - goal.translation[1]) * 1e3);
                    back[vi] += usize::from(lat.abs() <= plan.tolerance_mm);
                }
            }
        }
        eprintln!("volume {n}: subject {} session {}", pt.spec.subject, pt.spec.session);
    }
    println!("Midline sweep at the goals of {n} {split:?} volumes (`coordinator::midline`, default plan):\n");
    println!(
        "| view | goal from the midline, towards its side: median (mm) | SD | sweep − anatomy's midline: median | SD | max \\|·\\| | no midline | moved ±10–60 mm, back within {} mm |",
        plan.tolerance_mm
    );
    println!("|---|---|---|---|---|---|---|---|");
    for (vi, view) in StdView::ALL.into_iter().enumerate() {
        let (_, sd) = mean_std(&goal_from_mid[vi]);
        let (_, esd) = mean_std(&err[vi]);
        let emax = err[vi].iter().fold(0.0f64, |a, e| a.max(e.abs()));
        println!(
            "| {} | {:.1} | {sd:.1} | {:+.1} | {esd:.1} | {emax:.1} | {} | {} of {} |",
            view.name(),
            median(goal_from_mid[vi].clone()),
            median(err[vi].clone()),
            fails[vi],
            back[vi],
            tried[vi]
        );
    }
}
