//! Tuning aid: generates a phantom, prints its difficulty curves and writes previews to /tmp.
//! `cargo run --release -p sim_probe --example phantom_tune -- [small|full] [subject] [session]`

use sim_probe::phantom::{Phantom, PhantomSize, PhantomSpec, difficulty};
use sim_probe::{ImagingParams, Slicer};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let size = if a.get(1).map(String::as_str) == Some("full") { PhantomSize::Full } else { PhantomSize::Small };
    let subject = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(0);
    let session = a.get(3).and_then(|s| s.parse().ok()).unwrap_or(0);
    let t = std::time::Instant::now();
    let ph = Phantom::generate(&PhantomSpec { size, subject, session, ..Default::default() }).unwrap();
    println!("generated in {:.2} s", t.elapsed().as_secs_f64());
    let slicer = Slicer::new(&ph.volume);
    let params = ImagingParams::default();
    let refs = ph.reference_images(&slicer, &params);
    let imgs: Vec<&[u8]> = refs.iter().map(|(_, i)| i.as_slice()).collect();
    let (w, h, t) = sim_probe::preview::tile(&imgs, 150, 150, 3);
    sim_probe::preview::write_gray(std::path::Path::new("/tmp/ph_views.png"), w, h, &t).unwrap();
    let kin = sim_probe::ProbeKinematics::new(ph.skin.clone());
    let mut rng = sim_probe::noise::Rng::new(3);
    let gt = ph.view(sim_probe::StdView::Psl);
    let mut near: Vec<Vec<u8>> = vec![slicer.slice(&gt, &params)];
    for _ in 0..7 {
        let p =
            sim_probe::phantom::perturb(&kin, &gt, rng.range(0.0, 0.005), rng.range(0.0, 5f64.to_radians()), &mut rng);
        let img = slicer.slice(&p, &params);
        println!(
            "near ssim {:.3} d {:.1} mm θ {:.1}°",
            sim_probe::ssim::ssim(&near[0], &img, 150, 150),
            p.distance(&gt).0 * 1e3,
            p.distance(&gt).1.to_degrees()
        );
        near.push(img);
    }
    let imgs: Vec<&[u8]> = near.iter().map(|i| i.as_slice()).collect();
    let (w, h, t) = sim_probe::preview::tile(&imgs, 150, 150, 4);
    sim_probe::preview::write_gray(std::path::Path::new("/tmp/ph_near.png"), w, h, &t).unwrap();
    for d in difficulty(&ph, &slicer, &params, 40, 7) {
        println!("{:5} near {:.3} far {:.3}", d.view.name(), d.near_median(), d.far_median());
    }
}
