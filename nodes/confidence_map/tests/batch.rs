//! The lane-batched solver against the one-image solver (itself pinned to the official code's
//! map and to MONAI), a closed form, the official map, and bad images inside a batch.

use confidence_map::batch::{BatchSolver, MAX_LANES, available_lanes};
use confidence_map::{ConfidenceSolver, Error, Params};
use proptest::prelude::*;

mod common;

/// Speckle with a bright curved reflector and its shadow, different for every seed.
fn bmode(h: usize, w: usize, seed: u64) -> Vec<u8> {
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut img = vec![0u8; h * w];
    let depth = h as f64 * (0.3 + 0.4 * ((seed % 7) as f64 / 7.0));
    for r in 0..h {
        for c in 0..w {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let u = (c as f64 / w as f64 - 0.5) * 2.0;
            let surface = depth + 6.0 * u * u;
            let v = if (r as f64 - surface).abs() < 1.5 {
                250
            } else if r as f64 > surface && u.abs() < 0.6 {
                (x >> 60) as u8
            } else {
                40 + (x >> 57) as u8
            };
            img[r * w + c] = v;
        }
    }
    img
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

fn batch(solver: &mut BatchSolver, imgs: &[Vec<u8>]) -> (Vec<Vec<f64>>, Vec<Result<(), Error>>) {
    let (h, w) = (solver.height(), solver.width());
    let mut outs = vec![vec![-1.0; h * w]; imgs.len()];
    let refs: Vec<&[u8]> = imgs.iter().map(|v| v.as_slice()).collect();
    let mut o: Vec<&mut [f64]> = outs.iter_mut().map(|v| v.as_mut_slice()).collect();
    let res = solver.compute_into(&refs, &Params::default(), &mut o);
    (outs, res)
}

/// The solver with each lane kernel this CPU has (AVX-512's 8 lanes, AVX2's 4); two-row
/// images have none, so the fallback.
fn kernels(h: usize, w: usize) -> Vec<BatchSolver> {
    let lanes = available_lanes();
    eprintln!("lane kernels on this CPU: {lanes:?}");
    if h == 2 {
        let mut b = BatchSolver::new(h, w).unwrap();
        assert!(lanes.iter().all(|&l| !b.use_lanes(l)), "two rows: nothing to factor");
        assert!(!b.vectorized());
        return vec![b];
    }
    lanes
        .into_iter()
        .map(|l| {
            let mut b = BatchSolver::new(h, w).unwrap();
            assert!(b.use_lanes(l));
            b
        })
        .collect()
}

#[test]
fn batched_maps_equal_one_image_maps_at_150() {
    let (h, w) = (150, 150);
    let mut one = ConfidenceSolver::new(h, w).unwrap();
    for mut b in kernels(h, w) {
        eprintln!("kernel: {}", b.kernel_name());
        let imgs: Vec<Vec<u8>> = (0..b.lanes() as u64).map(|s| bmode(h, w, s + 1)).collect();
        for round in 0..2 {
            // The second round reuses the factor buffer, zeroed by the first round's solve:
            // nothing of the first batch may leak in.
            let imgs: Vec<Vec<u8>> = if round == 0 { imgs.clone() } else { imgs.iter().rev().cloned().collect() };
            let (outs, res) = batch(&mut b, &imgs);
            for (i, (img, out)) in imgs.iter().zip(&outs).enumerate() {
                assert!(res[i].is_ok(), "{:?}", res[i]);
                let d = max_diff(out, &one.compute(img, &Params::default()).unwrap());
                assert!(d <= 1e-9, "{}, round {round}, lane {i}: max diff {d:e}", b.kernel_name());
            }
        }
    }
}

#[test]
fn a_constant_image_in_a_lane_gives_the_uniform_chain() {
    // Closed form (as for the one-image solver): all weights equal, so the map is linear
    // in depth, whatever the other lanes hold.
    let (h, w) = (40, 25);
    let imgs = vec![bmode(h, w, 3), vec![7u8; h * w], bmode(h, w, 4)];
    let mut b = BatchSolver::new(h, w).unwrap();
    let (outs, res) = batch(&mut b, &imgs);
    assert!(res.iter().all(|r| r.is_ok()));
    for r in 0..h {
        let expected = 1.0 - r as f64 / (h - 1) as f64;
        for c in 0..w {
            let v = outs[1][r * w + c];
            assert!((v - expected).abs() < 1e-10, "({r},{c}) = {v}, expected {expected}");
        }
    }
}

#[test]
fn bad_images_get_their_own_error_and_the_rest_are_computed() {
    let (h, w) = (30, 20);
    let mut b = BatchSolver::new(h, w).unwrap();
    let mut one = ConfidenceSolver::new(h, w).unwrap();
    let good = bmode(h, w, 9);
    let imgs: Vec<Vec<f64>> = vec![
        good.iter().map(|&v| v as f64).collect(),
        {
            let mut v = vec![0.5; h * w];
            v[47] = f64::NAN;
            v
        },
        vec![0.5; h * w - 1],
    ];
    let refs: Vec<&[f64]> = imgs.iter().map(|v| v.as_slice()).collect();
    let mut outs = vec![vec![-1.0; h * w]; 3];
    let mut o: Vec<&mut [f64]> = outs.iter_mut().map(|v| v.as_mut_slice()).collect();
    let res = b.compute_into(&refs, &Params::default(), &mut o);
    assert!(res[0].is_ok());
    assert!(matches!(res[1], Err(Error::NotFinite { index: 47, row: 2, col: 7, .. })), "{:?}", res[1]);
    assert!(matches!(res[2], Err(Error::Size { .. })), "{:?}", res[2]);
    assert!(max_diff(&outs[0], &one.compute(&good, &Params::default()).unwrap()) <= 1e-9);
    assert!(outs[1].iter().chain(&outs[2]).all(|&v| v == -1.0), "a failed lane's output is left alone");
    // All bad: every lane says why, nothing is solved.
    let res = b.compute_into(&[&imgs[1][..]], &Params::default(), &mut [&mut outs[1][..]]);
    assert!(matches!(res[0], Err(Error::NotFinite { .. })));
    // Bad parameters fail every image the same way.
    let bad = Params { beta: f64::NAN, ..Params::default() };
    let res = b.compute_into(&[&imgs[0][..]], &bad, &mut [&mut outs[0][..]]);
    assert!(matches!(res[0], Err(Error::Param(_))));
    assert!(matches!(BatchSolver::new(1, 5), Err(Error::TooSmall { .. })));
    // Two rows: no unknowns, the map is the seeds themselves.
    let mut b2 = BatchSolver::new(2, 3).unwrap();
    let mut o2 = vec![-1.0; 6];
    assert!(b2.compute_into(&[&[1u8, 2, 3, 4, 5, 6][..]], &Params::default(), &mut [&mut o2[..]])[0].is_ok());
    assert_eq!(o2, [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]);
}

#[test]
fn one_at_a_time_fallback_gives_the_same_maps() {
    let (h, w) = (50, 40);
    let imgs: Vec<Vec<u8>> = (0..4).map(|s| bmode(h, w, s + 20)).collect();
    let mut b = BatchSolver::new(h, w).unwrap();
    let (lanes, _) = batch(&mut b, &imgs);
    b.force_one_at_a_time();
    assert!(!b.vectorized());
    assert!(b.lanes() >= imgs.len());
    let (single, res) = batch(&mut b, &imgs);
    assert!(res.iter().all(|r| r.is_ok()));
    for (a, s) in lanes.iter().zip(&single) {
        assert!(max_diff(a, s) <= 1e-9);
    }
}

#[test]
fn neck_image_in_a_batch_matches_the_official_map_within_1e_6() {
    let Some((img, reference)) = common::neck() else { return };
    let (h, w) = (img.height, img.width);
    // The other lanes: the image mirrored left–right and two synthetic ones.
    let mirrored: Vec<f64> = (0..h * w).map(|i| img.data[(i / w) * w + (w - 1 - i % w)]).collect();
    let synthetic = |s| bmode(h, w, s).into_iter().map(f64::from).collect::<Vec<f64>>();
    let imgs = [img.data.clone(), mirrored, synthetic(5), synthetic(6)];
    let params = Params { alpha: 2.0, beta: 90.0, gamma: 0.03 };
    let mut b = BatchSolver::new(h, w).unwrap();
    let mut outs = vec![vec![0.0; h * w]; imgs.len()];
    let refs: Vec<&[f64]> = imgs.iter().map(|v| v.as_slice()).collect();
    let mut o: Vec<&mut [f64]> = outs.iter_mut().map(|v| v.as_mut_slice()).collect();
    assert!(b.compute_into(&refs, &params, &mut o).iter().all(|r| r.is_ok()));
    let d = max_diff(&outs[0], &reference.data);
    eprintln!("batched neck map: max |ours − official| = {d:.3e}");
    assert!(d <= 1e-6, "max abs difference {d:e}");
    let mut one = ConfidenceSolver::new(h, w).unwrap();
    for (img, out) in imgs.iter().zip(&outs).skip(1) {
        assert!(max_diff(out, &one.compute(img, &params).unwrap()) <= 1e-9);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn any_batch_equals_its_images_one_by_one(h in 2usize..20, w in 1usize..20, n in 1usize..=MAX_LANES, seed in any::<u64>()) {
        let mut one = ConfidenceSolver::new(h, w).unwrap();
        for mut b in kernels(h, w) {
            let imgs: Vec<Vec<u8>> = (0..n.min(b.lanes()) as u64).map(|i| bmode(h, w, seed ^ i)).collect();
            let (outs, res) = batch(&mut b, &imgs);
            for (i, (img, out)) in imgs.iter().zip(&outs).enumerate() {
                prop_assert!(res[i].is_ok(), "{:?}", res[i]);
                let d = max_diff(out, &one.compute(img, &Params::default()).unwrap());
                prop_assert!(d <= 1e-9, "{}: {}x{} lane {}: {:e}", b.kernel_name(), h, w, i, d);
            }
        }
    }
}
