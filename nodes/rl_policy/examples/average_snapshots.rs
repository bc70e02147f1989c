//! Averages the weights of several snapshots of one run into one policy (stochastic weight
//! averaging along the run, after Izmailov et al. 2018, but with batch norm's running
//! statistics averaged too, not recomputed; `dqn::average_policies`). Tried on v2 and not
//! shipped: `docs/results/navigation_v2_swa/`.
//!
//! `cargo run --release -p rl_policy --example average_snapshots -- OUT_STEM STEM...`
//! (each STEM a policy's path without extension, e.g. `runs/x/snapshots/5000/psap_asr`; all
//! must share one `.yaml`, which OUT_STEM.yaml copies).
use std::path::{Path, PathBuf};

fn main() -> anyhow::Result<()> {
    let args: Vec<PathBuf> = std::env::args().skip(1).map(PathBuf::from).collect();
    anyhow::ensure!(args.len() >= 2, "usage: average_snapshots OUT_STEM STEM...");
    let stems: Vec<&Path> = args[1..].iter().map(PathBuf::as_path).collect();
    rl_policy::dqn::average_policies(&stems, &args[0])?;
    eprintln!("{}: the mean of {} snapshots", args[0].display(), stems.len());
    Ok(())
}
