// Tuning harness: per-map time of each solver on a 150×150 speckle image (not part of the API).
use confidence_map::{ConfidenceSolver, Ordering, Params};
fn main() {
    let n: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(150);
    let reps: usize = std::env::args().nth(2).and_then(|s| s.parse().ok()).unwrap_or(40);
    let mut x = 12345u64;
    let img: Vec<f64> = (0..n * n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 56) as f64
        })
        .collect();
    let only_mf = std::env::var_os("ONLY_ND").is_some();
    for ord in [Ordering::NestedDissection, Ordering::Amd] {
        if only_mf && ord != Ordering::NestedDissection {
            continue;
        }
        let mut s = ConfidenceSolver::with_ordering(n, n, ord).unwrap();
        let mut out = vec![0.0; n * n];
        let mut t: Vec<f64> = (0..reps)
            .map(|_| {
                let t0 = std::time::Instant::now();
                s.compute_into(&img, &Params::default(), &mut out).unwrap();
                t0.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        t.sort_by(f64::total_cmp);
        println!("{ord:?}: min {:.2} median {:.2} ms", t[0], t[t.len() / 2]);
    }
}
