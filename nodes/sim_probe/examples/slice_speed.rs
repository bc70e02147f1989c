use sim_probe::phantom::{Phantom, PhantomSpec};
use sim_probe::{ImagingParams, Slicer};
fn main() {
    let ph = Phantom::generate(&PhantomSpec::default()).unwrap();
    let slicer = Slicer::new(&ph.volume);
    let params = ImagingParams::default();
    let kin = sim_probe::ProbeKinematics::new(ph.skin.clone());
    let mut rng = sim_probe::noise::Rng::new(1);
    let walk = std::env::args().nth(1).is_some();
    let vi: usize = std::env::var("VIEW").ok().and_then(|v| v.parse().ok()).unwrap_or(0); let mut p = ph.views[vi].1;
    let poses: Vec<_> = (0..256).map(|_| if walk { p = kin.apply(&p, sim_probe::Action::ALL[(rng.next_u64() % 10) as usize], 0.002, 0.035).0; p } else { sim_probe::phantom::perturb(&kin, &ph.views[0].1, rng.range(0.0, 0.03), rng.range(0.0, 0.5), &mut rng) }).collect();
    let mut out = vec![0u8; 22500];
    let n = 20000;
    let t = std::time::Instant::now();
    let mut sum = 0u64;
    let same = std::env::var("SAME").is_ok(); for i in 0..n { slicer.slice_into(&poses[if same { 0 } else { i % 256 }], &params, &mut out); sum += out[11000] as u64; }
    let dt = t.elapsed().as_secs_f64();
    println!("fast {:.0} slices/s ({sum})", n as f64 / dt);
    let t = std::time::Instant::now();
    for i in 0..200 { let o = sim_probe::imaging::slice_reference(&ph.volume, &poses[i % 256], &params); sum += o[0] as u64; }
    println!("ref {:.0} slices/s", 200.0 / t.elapsed().as_secs_f64());
}
