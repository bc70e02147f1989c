//! Where the shadow-aware reward pulls the probe on v2 patients: the view's ROI mean
//! confidence c (the cpu preset's ×2 map) with the probe at its goal pose moved along the
//! spine (and across it), averaged over a split's volumes. The shadow term pays λ·Δc per step,
//! so a policy that follows it drifts towards the offset where λ·c is largest.
//!
//! `cargo run --release -p rl_policy --example reward_profile -- [train|intra|inter|select|population] [along|lateral]`
//! (v2 volumes from `data/cache`, made there on first use).
use confidence_map::roi::roi_means;
use rl_policy::env::{EnvConfig, NavEnv, view_roi};
use rl_policy::evaluate::mean_std;
use sim_probe::benchmark::Split;
use sim_probe::{Pose, StdView};

mod levels_common;

/// Offsets (mm) along or across the spine.
const OFFSETS: std::ops::RangeInclusive<i32> = -40..=40;
const STEP_MM: i32 = 2;

fn main() {
    let split: Split = std::env::args().nth(1).unwrap_or("train".into()).parse().expect("a split");
    let across = std::env::args().nth(2).is_some_and(|a| a == "lateral");
    let offsets: Vec<f64> = OFFSETS.step_by(STEP_MM as usize).map(f64::from).collect();
    // Per view, per offset: the λ·c of each volume.
    let mut lc = vec![vec![Vec::new(); offsets.len()]; 3];
    let cfg = EnvConfig { asr: true, confidence_downsample: 2, ..Default::default() };
    let mut n = 0;
    for pt in levels_common::patients(split) {
        n += 1;
        eprintln!("volume {n}: subject {} session {}", pt.spec.subject, pt.spec.session);
        for (vi, view) in StdView::ALL.into_iter().enumerate() {
            let mut env = NavEnv::new(&pt.ph, view, cfg).expect("an environment");
            let goal = pt.ph.view(view);
            let (roi, lambda) = view_roi(view);
            for (k, &o) in offsets.iter().enumerate() {
                let (lat, along) = if across { (o, 0.0) } else { (0.0, o) };
                let (dx, dy) = pt.ph.from_anatomy(lat, along);
                let mut p: Pose = goal;
                p.translation[0] += dx / 1000.0;
                p.translation[1] += dy / 1000.0;
                env.reset_at(p);
                lc[vi][k].push(lambda * roi_means(env.confidence_map(), 150, 150)[roi]);
            }
        }
    }
    let axis = if across { "lateral" } else { "along (cranial +)" };
    println!("λ·c of the view's ROI, mean (SE) over {n} {split:?} volumes, at the goal moved {axis}:\n");
    println!("| offset (mm) | PSL | PSAP | TSP |");
    println!("|---|---|---|---|");
    for (k, o) in offsets.iter().enumerate() {
        let cells: Vec<String> = (0..3)
            .map(|vi| {
                let v = &lc[vi][k];
                // The standard error from the population SD: σ/√(n − 1) = s/√n.
                let (m, sd) = mean_std(v);
                format!("{m:+.3} ({:.3})", sd / (v.len() as f64 - 1.0).max(1.0).sqrt())
            })
            .collect();
        println!("| {o:+} | {} |", cells.join(" | "));
    }
    println!();
    for (vi, view) in StdView::ALL.into_iter().enumerate() {
        let means: Vec<f64> = lc[vi].iter().map(|v| mean_std(v).0).collect();
        let zero = offsets.iter().position(|&o| o == 0.0).expect("0 among the offsets");
        let best = (0..means.len()).max_by(|&a, &b| means[a].total_cmp(&means[b])).expect("offsets");
        println!(
            "{}: λ·c at the goal {:+.3}; largest {:+.3} at {:+} mm",
            view.name(),
            means[zero],
            means[best],
            offsets[best]
        );
    }
}
