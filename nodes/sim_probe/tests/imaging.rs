//! The imaging model against closed forms, and the fast slicer against the per-pixel one.

use sim_probe::imaging::{Fan, slice_reference};
use sim_probe::noise::Rng;
use sim_probe::volume::{Volume, Voxels};
use sim_probe::{ImagingParams, Mat3, Pose, Slicer};

/// A volume filled with f(world mm), 0.5 mm voxels, a rotated grid when `rotated`.
fn filled(dims: [usize; 3], rotated: bool, f: impl Fn([f64; 3]) -> f64) -> Volume {
    let axes = if rotated {
        let r = Mat3::from_axis_angle([0.2, 0.3, 1.0], 0.35);
        [r.col(0), r.col(1), r.col(2)]
    } else {
        sim_probe::volume::IDENTITY_AXES
    };
    let mut v = Volume { dims, spacing: [0.5, 0.5, 0.5], origin: [10.0, -20.0, 5.0], axes, voxels: Voxels::U8(vec![]) };
    let mut data = Vec::with_capacity(dims.iter().product());
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                data.push(f(v.world_from_index([i as f64, j as f64, k as f64])).round().clamp(0.0, 255.0) as u8);
            }
        }
    }
    v.voxels = Voxels::U8(data);
    v
}

fn random_pose_inside(rng: &mut Rng, v: &Volume) -> Pose {
    let c = v.world_from_index([0, 1, 2].map(|a| v.dims[a] as f64 / 2.0));
    let axis = [rng.normal(), rng.normal(), rng.normal()];
    let r = Mat3::from_axis_angle(axis, rng.range(0.0, 3.1));
    Pose::new(r, [0, 1, 2].map(|a| (c[a] + rng.range(-20.0, 20.0)) / 1000.0))
}

#[test]
fn linear_function_is_reproduced_at_pixel_centres() {
    // Trilinear interpolation is exact for an affine function; the only errors are the
    // rounding of the stored voxels and of the output (≤ 1 grey level in all).
    let f = |p: [f64; 3]| 128.0 + 0.9 * (p[0] - 40.0) - 0.7 * (p[1] + 5.0) + 0.5 * (p[2] - 30.0);
    let v = filled([120, 110, 100], true, f);
    let params = ImagingParams { width: 64, height: 48, pixel_m: 0.0004, fan: None };
    let slicers =
        [Slicer::new(&v), Slicer::new(&v).without_avx512(), Slicer::new(&v).bricked(), Slicer::new(&v).without_simd()];
    let mut rng = Rng::new(1);
    let mut checked = 0;
    for _ in 0..40 {
        let pose = random_pose_inside(&mut rng, &v);
        let imgs: Vec<Vec<u8>> = slicers.iter().map(|s| s.slice(&pose, &params)).collect();
        let reference = slice_reference(&v, &pose, &params);
        for r in 0..params.height {
            for c in 0..params.width {
                let p = sim_probe::geom::scale(pose.transform_point(params.pixel_position(r, c)), 1000.0);
                let idx = v.index_from_world(p);
                let inside = (0..3).all(|a| idx[a] >= 0.0 && idx[a] <= (v.dims[a] - 1) as f64);
                let want = f(p);
                if inside && (2.0..253.0).contains(&want) {
                    for img in imgs.iter().chain([&reference]) {
                        let got = img[r * params.width + c] as f64;
                        assert!((got - want).abs() <= 1.0 + 1e-9, "pixel ({r},{c}): {got} vs {want}");
                    }
                    checked += 1;
                }
            }
        }
    }
    assert!(checked > 20_000, "only {checked} pixels were inside");
}

#[test]
fn smooth_function_within_interpolation_error() {
    // f = 128 + 100 sin(x/4) cos(y/5) sin(z/6) (mm): |f''| ≤ 100/16, so trilinear error ≤
    // 3 · h²/8 · 100/16 with h = 0.5 mm, plus 1 for rounding.
    let f = |p: [f64; 3]| 128.0 + 100.0 * (p[0] / 4.0).sin() * (p[1] / 5.0).cos() * (p[2] / 6.0).sin();
    let v = filled([100, 100, 100], false, f);
    let params = ImagingParams { width: 40, height: 40, pixel_m: 0.0007, fan: None };
    let bound = 3.0 * 0.25 / 8.0 * 100.0 / 16.0 + 1.0;
    let s = Slicer::new(&v);
    let mut rng = Rng::new(2);
    for _ in 0..30 {
        let pose = random_pose_inside(&mut rng, &v);
        let img = s.slice(&pose, &params);
        for r in 0..params.height {
            for c in 0..params.width {
                let p = sim_probe::geom::scale(pose.transform_point(params.pixel_position(r, c)), 1000.0);
                let idx = v.index_from_world(p);
                if (0..3).all(|a| idx[a] >= 0.0 && idx[a] <= (v.dims[a] - 1) as f64) {
                    let got = img[r * params.width + c] as f64;
                    assert!((got - f(p)).abs() <= bound, "{got} vs {} (bound {bound})", f(p));
                }
            }
        }
    }
}

#[test]
fn identity_pose_slice_is_the_voxel_row_it_lies_on() {
    let mut rng = Rng::new(3);
    let dims = [20usize, 160, 170];
    let data: Vec<u8> = (0..dims.iter().product::<usize>()).map(|_| (rng.next_u64() % 256) as u8).collect();
    let v = Volume::new(dims, [0.5; 3], [0.0; 3], Voxels::U8(data.clone())).unwrap();
    let params = ImagingParams::default();
    // Column c at y = c · 0.5 mm and row r at z = (10 + r) · 0.5 mm, in the plane x = 7 · 0.5 mm.
    let pose = Pose::new(Mat3::IDENTITY, [0.0035, 74.5 * 0.0005, 0.005]);
    for s in
        [Slicer::new(&v), Slicer::new(&v).without_avx512(), Slicer::new(&v).bricked(), Slicer::new(&v).without_simd()]
    {
        let img = s.slice(&pose, &params);
        for r in 0..150 {
            for c in 0..150 {
                assert_eq!(img[r * 150 + c], data[7 + dims[0] * (c + dims[1] * (10 + r))], "({r},{c})");
            }
        }
    }
    assert_eq!(slice_reference(&v, &pose, &params), Slicer::new(&v).slice(&pose, &params));
}

#[test]
fn zero_outside_the_volume_and_fan_mask() {
    let v = filled([40, 40, 40], false, |_| 200.0);
    let params = ImagingParams::default();
    let s = Slicer::new(&v);
    // Far away: all zero.
    assert!(s.slice(&Pose::new(Mat3::IDENTITY, [1.0, 1.0, 1.0]), &params).iter().all(|&p| p == 0));
    // The fan keeps the sector only.
    let fan = ImagingParams { fan: Some(Fan { radius_m: 0.04, half_angle_deg: 30.0 }), ..params };
    let c = v.world_from_index([20.0, 20.0, 0.0]);
    let pose = Pose::new(Mat3::IDENTITY, [c[0] / 1000.0, c[1] / 1000.0, c[2] / 1000.0]);
    let img = s.slice(&pose, &fan);
    let mask = fan.mask().unwrap();
    assert!(img.iter().zip(&mask).all(|(p, m)| *m || *p == 0));
    assert!(!mask[0] && mask[149 * 150 + 75] && mask[75] && !mask[149]);
    assert_eq!(img, slice_reference(&v, &pose, &fan));
}

#[test]
fn fast_and_reference_agree_on_random_poses() {
    let mut rng = Rng::new(4);
    let dims = [90usize, 80, 70];
    let data: Vec<u8> = (0..dims.iter().product::<usize>()).map(|_| (rng.next_u64() % 256) as u8).collect();
    let mut v = Volume::new(dims, [0.6, 0.5, 0.7], [3.0, -4.0, 5.0], Voxels::U8(data)).unwrap();
    let r = Mat3::from_axis_angle([1.0, -0.5, 0.2], 0.8);
    v.axes = [r.col(0), r.col(1), r.col(2)];
    let params = ImagingParams { width: 150, height: 150, pixel_m: 0.0003, fan: None };
    let slicers =
        [Slicer::new(&v), Slicer::new(&v).without_avx512(), Slicer::new(&v).bricked(), Slicer::new(&v).without_simd()];
    for _ in 0..50 {
        let pose = random_pose_inside(&mut rng, &v);
        let want = slice_reference(&v, &pose, &params);
        for img in slicers.iter().map(|s| s.slice(&pose, &params)) {
            let worst = img.iter().zip(&want).map(|(a, b)| (*a as i32 - *b as i32).abs()).max().unwrap();
            assert!(worst <= 1, "differs by {worst}");
        }
    }
}

#[test]
fn cell_kernels_write_the_same_bytes_on_avx2_and_avx512() {
    // Row8 repeats Row16's arithmetic lane for lane, so every x86 machine with AVX2 slices
    // the same images (and the RL benchmark replays the same trajectories).
    let mut rng = Rng::new(5);
    let dims = [90usize, 80, 70];
    let data: Vec<u8> = (0..dims.iter().product::<usize>()).map(|_| (rng.next_u64() % 256) as u8).collect();
    let v = Volume::new(dims, [0.6, 0.5, 0.7], [3.0, -4.0, 5.0], Voxels::U8(data)).unwrap();
    let fast = Slicer::new(&v);
    let avx2 = fast.clone().without_avx512();
    if !std::is_x86_feature_detected!("avx2") || !std::is_x86_feature_detected!("fma") {
        eprintln!("SKIP: this CPU has no AVX2 + FMA");
        return;
    }
    assert_eq!(avx2.path(), sim_probe::imaging::Path::Avx2Cells);
    assert_eq!(fast.clone().bricked().path(), sim_probe::imaging::Path::Avx2);
    let params = ImagingParams { width: 150, height: 150, pixel_m: 0.0003, fan: None };
    for _ in 0..50 {
        let pose = random_pose_inside(&mut rng, &v);
        let (a, b) = (fast.slice(&pose, &params), avx2.slice(&pose, &params));
        assert!(a.iter().any(|&p| p != 0));
        assert_eq!(a, b, "AVX-512 and AVX2 cell kernels differ ({:?} path)", fast.path());
    }
    if fast.path() != sim_probe::imaging::Path::Avx512 {
        eprintln!("this CPU has no AVX-512: both slicers ran the AVX2 cell kernel");
    }
}
