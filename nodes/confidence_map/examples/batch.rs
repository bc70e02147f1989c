// Tuning harness for the lane-batched solver (not part of the API): per-map time against the
// one-image solver on the same speckle images, and the largest difference.
// `LANES=4 RELAX=8:1.0,32:0.3 LEAF=32 cargo run --release -p confidence_map --example batch -- 150 10`
use confidence_map::batch::BatchSolver;
use confidence_map::{ConfidenceSolver, Params};

fn main() {
    let n: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(150);
    let reps: usize = std::env::args().nth(2).and_then(|s| s.parse().ok()).unwrap_or(10);
    let leaf: usize = std::env::var("LEAF").ok().and_then(|s| s.parse().ok()).unwrap_or(32);
    let relax: Option<Vec<(usize, f64)>> = std::env::var("RELAX").ok().map(|s| {
        s.split(',')
            .filter(|p| !p.is_empty())
            .map(|p| {
                let (a, b) = p.split_once(':').unwrap();
                (a.parse().unwrap(), b.parse().unwrap())
            })
            .collect()
    });
    let mut b = match &relax {
        Some(r) => BatchSolver::with_options(n, n, leaf, Some(r)).unwrap(),
        None => BatchSolver::new(n, n).unwrap(),
    };
    if let Some(l) = std::env::var("LANES").ok().and_then(|s| s.parse().ok()) {
        assert!(b.use_lanes(l), "this CPU has no {l}-lane kernel");
    }
    let lanes = b.lanes();
    println!("kernel: {}", b.kernel_name());
    let mut x = 12345u64;
    let imgs: Vec<Vec<f64>> = (0..lanes)
        .map(|_| {
            (0..n * n)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    (x >> 56) as f64
                })
                .collect()
        })
        .collect();
    let mut s = ConfidenceSolver::new(n, n).unwrap();
    let (mut exact, mut t) = (vec![], vec![]);
    for _ in 0..reps {
        exact.clear();
        for img in &imgs {
            let t0 = std::time::Instant::now();
            exact.push(s.compute(img, &Params::default()).unwrap());
            t.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    t.sort_by(f64::total_cmp);
    println!("one image at a time: min {:.2} median {:.2} ms", t[0], t[t.len() / 2]);

    let mut outs = vec![vec![0.0; n * n]; lanes];
    let (mut t, mut ph) = (vec![], vec![]);
    for _ in 0..reps {
        let refs: Vec<&[f64]> = imgs.iter().map(|v| v.as_slice()).collect();
        let mut o: Vec<&mut [f64]> = outs.iter_mut().map(|v| v.as_mut_slice()).collect();
        let t0 = std::time::Instant::now();
        let r = b.compute_into(&refs, &Params::default(), &mut o);
        t.push(t0.elapsed().as_secs_f64() * 1e3 / lanes as f64);
        ph.push(b.last_phases.map(|s| s * 1e3 / lanes as f64));
        assert!(r.iter().all(|r| r.is_ok()), "{r:?}");
    }
    let diff =
        outs.iter().zip(&exact).flat_map(|(o, e)| o.iter().zip(e).map(|(a, b)| (a - b).abs())).fold(0.0, f64::max);
    let st = b.factor_stats();
    t.sort_by(f64::total_cmp);
    ph.sort_by(|a, b| a.iter().sum::<f64>().total_cmp(&b.iter().sum::<f64>()));
    let p = ph[ph.len() / 2];
    println!(
        "batch of {lanes}: per map min {:.2} median {:.2} ms (assemble {:.2}, factor {:.2}, solve {:.2}), max diff {diff:.1e}",
        t[0],
        t[t.len() / 2],
        p[0],
        p[1],
        p[2]
    );
    println!(
        "  supernodes {}, factor entries {}, panel {:.1} M FMA, update {:.1} M FMA, scattered {:.2} M",
        st.0,
        b.factor_nnz(),
        st.1 / 1e6,
        st.2 / 1e6,
        st.3 / 1e6
    );
}
