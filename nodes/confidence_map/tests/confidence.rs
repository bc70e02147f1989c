//! The confidence map against the official code's output on a real image, closed forms,
//! and invariants over random images.

use confidence_map::{ConfidenceSolver, Error, Ordering, Params, confidence_map, png_gray};
use proptest::prelude::*;
use sononav_msgs::testdata;

mod common;

#[test]
fn neck_image_matches_the_official_map_within_1e_6() {
    let Some((img, reference)) = common::neck() else { return };
    assert_eq!((reference.rows, reference.cols), (img.height, img.width));
    let params = Params { alpha: 2.0, beta: 90.0, gamma: 0.03 };
    for ordering in [Ordering::NestedDissection, Ordering::Amd] {
        let mut solver = ConfidenceSolver::with_ordering(img.height, img.width, ordering).unwrap();
        let map = solver.compute(&img.data, &params).unwrap();
        let max_diff = map.iter().zip(&reference.data).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        eprintln!("{ordering:?}: max |ours − official| = {max_diff:.3e} over {} pixels", map.len());
        assert!(max_diff <= 1e-6, "{ordering:?}: max abs difference {max_diff:e}");
    }
}

#[test]
fn constant_image_gives_the_uniform_chain() {
    // All differences vanish: every edge weight is exp(0) + 1e-5, so each column is a
    // uniform chain coupled to identical neighbours — the map is linear in depth.
    let (h, w) = (40, 25);
    let img = vec![7u8; h * w];
    let map = confidence_map(&img, h, w, &Params::default()).unwrap();
    for r in 0..h {
        let expected = 1.0 - r as f64 / (h - 1) as f64;
        for c in 0..w {
            let v = map[r * w + c];
            assert!((v - expected).abs() < 1e-10, "({r},{c}) = {v}, expected {expected}");
        }
    }
}

#[test]
fn black_below_a_bright_line_is_shadow() {
    let (h, w) = (60, 40);
    let mut img = vec![0u8; h * w];
    // Bright speckle-free tissue above, a bright reflector at row 20, nothing below.
    for r in 0..20 {
        for c in 0..w {
            img[r * w + c] = 120;
        }
    }
    for c in 0..w {
        img[20 * w + c] = 255;
    }
    let map = confidence_map(&img, h, w, &Params::default()).unwrap();
    let below: f64 = map[22 * w..(h - 1) * w].iter().cloned().fold(0.0, f64::max);
    let above: f64 = map[w..19 * w].iter().cloned().fold(1.0, f64::min);
    assert!(below < 1e-3, "confidence below the reflector should be ~0, max is {below}");
    assert!(above > 0.5, "confidence above the reflector stays high, min is {above}");
}

#[test]
fn two_row_image_is_just_the_boundary() {
    let map = confidence_map(&[1u8, 2, 3, 4], 2, 2, &Params::default()).unwrap();
    assert_eq!(map, [1.0, 1.0, 0.0, 0.0]);
}

#[test]
fn bad_input_is_a_clear_error() {
    assert!(matches!(ConfidenceSolver::new(1, 10), Err(Error::TooSmall { .. })));
    assert!(matches!(ConfidenceSolver::new(0, 0), Err(Error::TooSmall { .. })));
    assert!(matches!(
        confidence_map::<u8>(&[], 0, 5, &Params::default()),
        Err(Error::Size { .. } | Error::TooSmall { .. })
    ));
    let mut s = ConfidenceSolver::new(4, 4).unwrap();
    assert!(matches!(s.compute(&[0u8; 15], &Params::default()), Err(Error::Size { .. })));
    let mut img = vec![0.5f64; 16];
    img[6] = f64::NAN;
    let e = s.compute(&img, &Params::default()).unwrap_err();
    assert!(matches!(e, Error::NotFinite { index: 6, row: 1, col: 2, value } if value.is_nan()), "{e}");
    assert!(e.to_string().contains("row 1, column 2"));
    let bad = Params { beta: f64::INFINITY, ..Params::default() };
    assert!(matches!(s.compute(&[0u8; 16], &bad), Err(Error::Param(_))));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn maps_are_in_unit_range_with_fixed_boundary_rows(h in 2usize..24, w in 1usize..24, seed in any::<u64>()) {
        let mut x = seed | 1;
        let img: Vec<u8> = (0..h * w).map(|_| { x ^= x << 13; x ^= x >> 7; x ^= x << 17; (x >> 56) as u8 }).collect();
        let map = confidence_map(&img, h, w, &Params::default()).unwrap();
        prop_assert!(map.iter().all(|v| (-1e-12..=1.0 + 1e-12).contains(v)));
        prop_assert!(map[..w].iter().all(|v| *v == 1.0));
        prop_assert!(map[(h - 1) * w..].iter().all(|v| *v == 0.0));
        // Harmonic: each interior value is the weighted mean of its neighbours, so it lies
        // between their min and max (discrete maximum principle).
        for r in 1..h - 1 {
            for c in 0..w {
                let mut lo: f64 = 1.0;
                let mut hi: f64 = 0.0;
                for (dr, dc) in [(-1i64, -1i64), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)] {
                    let (rr, cc) = (r as i64 + dr, c as i64 + dc);
                    if rr >= 0 && (rr as usize) < h && cc >= 0 && (cc as usize) < w {
                        let v = map[rr as usize * w + cc as usize];
                        lo = lo.min(v);
                        hi = hi.max(v);
                    }
                }
                let v = map[r * w + c];
                prop_assert!(v >= lo - 1e-9 && v <= hi + 1e-9, "({r},{c}) = {v} outside [{lo}, {hi}]");
            }
        }
        // Intensity scale does not matter (min–max normalisation).
        let scaled: Vec<f64> = img.iter().map(|&v| v as f64 * 3.7 + 11.0).collect();
        let map2 = confidence_map(&scaled, h, w, &Params::default()).unwrap();
        let d = map.iter().zip(&map2).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        prop_assert!(d < 1e-9, "scale changed the map by {d}");
    }
}

#[test]
fn fast_mode_error_on_the_neck_image_is_small_and_stated() {
    let Some(png) = testdata::shared("confidence_map/neck_input.png") else { return };
    let img = png_gray::read(&png).unwrap();
    let params = Params::default();
    let exact = confidence_map(&img.data, img.height, img.width, &params).unwrap();
    // Measured on this image: ×2 max 0.22, mean 0.023 (×4: max 0.37, mean 0.068 — too coarse
    // to recommend). Tolerances add margin.
    {
        let (factor, max_tol, mean_tol) = (2usize, 0.3, 0.03);
        let mut fast = confidence_map::fast::FastConfidence::new(img.height, img.width, factor).unwrap();
        let mut out = vec![0.0; exact.len()];
        fast.compute_into(&img.data, &params, &mut out).unwrap();
        let diffs: Vec<f64> = out.iter().zip(&exact).map(|(a, b)| (a - b).abs()).collect();
        let max = diffs.iter().cloned().fold(0.0, f64::max);
        let mean = diffs.iter().sum::<f64>() / diffs.len() as f64;
        eprintln!("fast ×{factor}: max |fast − exact| = {max:.4}, mean = {mean:.5}");
        assert!(max < max_tol && mean < mean_tol, "×{factor}: max {max}, mean {mean}");
        assert!(out[..img.width].iter().all(|v| *v == 1.0));
        assert!(out.iter().all(|v| (0.0..=1.0).contains(v)));
    }
    assert!(confidence_map::fast::FastConfidence::new(10, 10, 0).is_err());
}
