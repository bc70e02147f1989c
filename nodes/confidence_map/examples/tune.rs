// Tuning harness: phase timings for leaf sizes and relaxations (not part of the API).
use confidence_map::{ConfidenceSolver, Ordering, Params};
fn main() {
    let n: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(150);
    let mut x = 12345u64;
    let img: Vec<f64> = (0..n * n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 56) as f64
        })
        .collect();
    let relaxes: [Option<&[(usize, f64)]>; 5] = [
        Some(&[(4, 1.0), (16, 0.8), (48, 0.1), (usize::MAX, 0.05)]),
        Some(&[(8, 1.0), (32, 0.6), (128, 0.2), (usize::MAX, 0.05)]),
        Some(&[(16, 1.0), (64, 0.5), (usize::MAX, 0.1)]),
        Some(&[(32, 1.0), (128, 0.4), (usize::MAX, 0.15)]),
        Some(&[(64, 1.0), (usize::MAX, 0.2)]),
    ];
    for leaf in [8, 32, 128] {
        for (ri, relax) in relaxes.iter().enumerate() {
            let mut s = ConfidenceSolver::with_options(n, n, Ordering::NestedDissection, leaf, *relax).unwrap();
            let mut best = [f64::MAX; 4];
            for _ in 0..40 {
                let p = s.profile(&img, &Params::default());
                for k in 0..4 {
                    best[k] = best[k].min(p[k]);
                }
            }
            let (ns, fl) = s.flops();
            println!(
                "leaf {leaf:4} relax {ri} nnz {:8} supernodes {ns} MFlop {:.0} GF/s {:.1}: weights {:.2} assemble {:.2} factor {:.2} solve {:.2} total {:.2}",
                s.factor_nnz(),
                fl / 1e6,
                fl / 1e6 / best[2],
                best[0],
                best[1],
                best[2],
                best[3],
                best.iter().sum::<f64>()
            );
        }
    }
}
