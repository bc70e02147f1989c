//! Our reconstruction of PLUS's tracked spine-phantom sequence against PLUS's own
//! reconstruction of it (../shared/data/plus): the same grid within one voxel, and voxels that
//! correlate at r ≥ 0.9 where both are filled.

use sim_probe::io::metaimage::Sequence;
use sim_probe::reconstruct::{PlusConfig, output_grid, plus_frames, reconstruct_into};
use sononav_msgs::testdata::shared;

#[test]
fn reconstruction_matches_plus_on_its_spine_phantom_sequence() {
    let (Some(seq_path), Some(xml), Some(reference)) = (
        shared("plus/SpinePhantomFreehand.igs.mha"),
        shared("plus/PlusDeviceSet_SpinePhantomFreehandReconstructionOnly.xml"),
        shared("plus/SpinePhantomFreehandReconstructed.mha"),
    ) else {
        return;
    };
    let seq = Sequence::read(&seq_path).unwrap();
    let cfg = PlusConfig::parse(&std::fs::read_to_string(xml).unwrap(), "Probe").unwrap();
    assert_eq!(cfg.recon.spacing, [0.5; 3]);
    assert_eq!(cfg.recon.stick_length, 9);
    let pixels = seq.image.volume.to_u8();
    let frames = plus_frames(&seq, &pixels, &cfg.image_to_probe, "Probe", "Reference").unwrap();
    assert_eq!(frames.len(), 21);
    let plus = sim_probe::io::read_volume(&reference).unwrap();

    let (origin, dims) = output_grid(&frames, &cfg.recon).unwrap();
    for a in 0..3 {
        assert!((origin[a] - plus.origin[a]).abs() <= 0.5, "origin {origin:?} vs PLUS {:?}", plus.origin);
        assert!(dims[a].abs_diff(plus.dims[a]) <= 1, "dims {dims:?} vs PLUS {:?}", plus.dims);
    }

    // Voxel by voxel on PLUS's own grid.
    let ours = reconstruct_into(&frames, &cfg.recon, plus.origin, plus.dims).unwrap();
    let a = ours.volume.to_u8();
    let b = plus.to_u8();
    let both: Vec<(f64, f64)> = a
        .iter()
        .zip(&b)
        .zip(&ours.filled)
        .filter(|((_, p), f)| **f && **p > 0)
        .map(|((x, y), _)| (*x as f64, *y as f64))
        .collect();
    let n = both.len() as f64;
    let (mx, my) = both.iter().fold((0.0, 0.0), |s, p| (s.0 + p.0 / n, s.1 + p.1 / n));
    let (sxy, sxx, syy) = both.iter().fold((0.0, 0.0, 0.0), |s, p| {
        (s.0 + (p.0 - mx) * (p.1 - my), s.1 + (p.0 - mx).powi(2), s.2 + (p.1 - my).powi(2))
    });
    let r = sxy / (sxx * syy).sqrt();
    let plus_filled = b.iter().filter(|v| **v > 0).count();
    eprintln!(
        "origin {origin:?} dims {dims:?} (PLUS {:?} {:?}); r = {r:.4} over {} voxels (PLUS fills {plus_filled}, we {} + {} by sticks)",
        plus.origin,
        plus.dims,
        both.len(),
        ours.filled.iter().filter(|f| **f).count(),
        ours.holes_filled
    );
    assert!(both.len() > plus_filled / 2, "too little overlap");
    assert!(r >= 0.9, "Pearson r {r:.4} < 0.9");
}
