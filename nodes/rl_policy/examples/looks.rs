//! A picture of `train-policy --augment`: the top row is one view at its goal in four training
//! subjects (the variation the policy has to carry over), the bottom row the first subject's
//! image under four random looks (`env::Look`), as training shows it.
//!
//! `cargo run --release -p rl_policy --example looks -- [psl|psap|tsp] [OUT.png]`
//! (v2 volumes from `data/cache`, made there on first use).
use rl_policy::env::Look;
use scan_model::Rng;
use sim_probe::benchmark::Split;
use sim_probe::{ImagingParams, Slicer, StdView};

mod levels_common;

fn main() {
    let view: StdView = std::env::args().nth(1).unwrap_or("psap".into()).parse().expect("a view");
    let out = std::env::args().nth(2).unwrap_or("looks.png".into());
    let params = ImagingParams::default();
    // Session 0 of four subjects (the train split lists two sessions per subject).
    let images: Vec<Vec<u8>> = levels_common::patients(Split::Train)
        .filter(|p| p.spec.session == 0)
        .take(4)
        .map(|p| Slicer::new(&p.ph.volume).slice(&p.ph.view(view), &params))
        .collect();
    let mut rng = Rng::new(7);
    let looks: Vec<Look> = (0..4).map(|_| Look::random(&mut rng)).collect();
    let mut tiles: Vec<Vec<u8>> = images.clone();
    tiles.extend(looks.iter().map(|l| l.apply(&images[0], 150)));
    let refs: Vec<&[u8]> = tiles.iter().map(Vec::as_slice).collect();
    let (w, h, data) = sim_probe::preview::tile(&refs, 150, 150, 4);
    sim_probe::preview::write_gray(std::path::Path::new(&out), w, h, &data).expect("the PNG");
    for (i, l) in looks.iter().enumerate() {
        println!(
            "look {}: zoom {:.3}, shift {:+.1} px, gain {:.3}, gamma {:.3}",
            i + 1,
            l.zoom,
            l.shift_px,
            l.gain,
            l.gamma
        );
    }
    println!("wrote {out}");
}
