//! How alike are the images of a pose and of its mirror image across the spine's midline?
//!
//! The procedural phantom's bones are left–right symmetric (`bone_top` uses |u|), so the
//! image at (u, ψ) — lateral offset u from the midline, yaw ψ from the PSL orientation —
//! equals the image at (−u, −ψ) up to the speckle and small skin terms. This prints the
//! Pearson correlation of such pairs on validation volumes, beside that of a pose and a
//! nearby one (≤ 2 mm, ≤ 2°) and of two unrelated poses.
//!
//! `cargo run --release -p sim_probe --example mirror_probe`

use sim_probe::benchmark::{Split, volumes};
use sim_probe::noise::Rng;
use sim_probe::{ImagingParams, Phantom, PhantomSize, Pose, ProbeKinematics, Slicer, StdView};

fn corr(a: &[u8], b: &[u8]) -> f64 {
    let n = a.len() as f64;
    let mean = |v: &[u8]| v.iter().map(|&x| x as f64).sum::<f64>() / n;
    let (ma, mb) = (mean(a), mean(b));
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (&x, &y) in a.iter().zip(b) {
        let (dx, dy) = (x as f64 - ma, y as f64 - mb);
        sab += dx * dy;
        saa += dx * dx;
        sbb += dy * dy;
    }
    sab / (saa * sbb).sqrt()
}

/// Yaw of an upright probe: its array axis (+y) is (−sin ψ, cos ψ).
fn yaw(p: &Pose) -> f64 {
    let py = p.rotation.col(1);
    (-py[0]).atan2(py[1])
}

fn median(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[v.len() / 2], v[v.len() / 10])
}

fn main() {
    let params = ImagingParams::default();
    println!(
        "| volume | PSL goal ↔ mirror: distance, r | goal ↔ 2 mm / 5 mm off: r | random poses: r(pose, mirror) | r(pose, ≤ 2 mm / 2° off) | r(two random poses) |"
    );
    println!("|---|---|---|---|---|---|");
    for spec in volumes(Split::Val, 0, PhantomSize::Full).into_iter().take(4) {
        let ph = Phantom::generate(&spec).expect("phantom");
        let kin = ProbeKinematics::new(ph.skin.clone());
        let slicer = Slicer::new(&ph.volume);
        let img = |p: &Pose| slicer.slice(p, &params);
        let g = ph.view(StdView::Psl);
        // The midline: through the TSP position (u = 0), along the PSL array axis.
        let dir = g.rotation.col(1);
        let o = ph.view(StdView::Tsp).translation;
        let psi0 = yaw(&g);
        let mirror = |x: f64, y: f64, psi: f64| {
            let a = (x - o[0]) * dir[0] + (y - o[1]) * dir[1];
            let (fx, fy) = (o[0] + a * dir[0], o[1] + a * dir[1]);
            kin.upright(2.0 * fx - x, 2.0 * fy - y, 2.0 * psi0 - psi)
        };
        let along_elevation = |d: f64| {
            let e = g.rotation.col(0);
            kin.upright(g.translation[0] + d * e[0], g.translation[1] + d * e[1], psi0)
        };
        let gi = img(&g);
        let gm = mirror(g.translation[0], g.translation[1], psi0);
        let dist = (gm.translation[0] - g.translation[0]).hypot(gm.translation[1] - g.translation[1]);
        let mut rng = Rng::new(7);
        let (mut rm, mut rn, mut ru) = (vec![], vec![], vec![]);
        let random = |rng: &mut Rng| {
            let x = g.translation[0] + rng.range(-0.035, 0.035);
            let y = g.translation[1] + rng.range(-0.05, 0.05);
            (x, y, rng.range(0.0, std::f64::consts::TAU))
        };
        for _ in 0..200 {
            let (x, y, psi) = random(&mut rng);
            let p = img(&kin.upright(x, y, psi));
            rm.push(corr(&p, &img(&mirror(x, y, psi))));
            let near =
                kin.upright(x + rng.range(-0.002, 0.002), y + rng.range(-0.002, 0.002), psi + rng.range(-0.035, 0.035));
            rn.push(corr(&p, &img(&near)));
            let (x2, y2, psi2) = random(&mut rng);
            ru.push(corr(&p, &img(&kin.upright(x2, y2, psi2))));
        }
        let ((m, m10), (n, n10), (u, u10)) = (median(rm), median(rn), median(ru));
        println!(
            "| subject {} session {} | {:.1} mm, {:.3} | {:.3} / {:.3} | median {m:.3} (10 %: {m10:.3}) | median {n:.3} (10 %: {n10:.3}) | median {u:.3} (10 %: {u10:.3}) |",
            spec.subject,
            spec.session,
            dist * 1000.0,
            corr(&gi, &img(&gm)),
            corr(&gi, &img(&along_elevation(0.002))),
            corr(&gi, &img(&along_elevation(0.005))),
        );
    }
}
