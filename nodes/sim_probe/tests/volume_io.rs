//! Volume files: PLUS's real data, lossless round trips of every format, and bad files.

use sim_probe::io::metaimage::{self, MetaImage, Sequence};
use sim_probe::io::{Fault, read_volume, write_volume};
use sim_probe::volume::{Volume, Voxels};
use sononav_msgs::testdata::shared;
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sim_probe_io_{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

#[test]
fn plus_sequence_has_21_tracked_frames() {
    let Some(p) = shared("plus/SpinePhantomFreehand.igs.mha") else { return };
    let seq = Sequence::read(&p).unwrap();
    assert_eq!((seq.width(), seq.height(), seq.frames.len()), (820, 616, 21));
    assert_eq!(seq.image.field("UltrasoundImageOrientation"), Some("MFA"));
    for f in &seq.frames {
        let t = &f.transforms["ProbeToTracker"];
        assert!(t.ok && f.image_ok);
        assert_eq!(&t.matrix[12..], &[0.0, 0.0, 0.0, 1.0]);
        // The rotation part is orthonormal.
        let col = |j: usize| [t.matrix[j], t.matrix[4 + j], t.matrix[8 + j]];
        for j in 0..3 {
            assert!((sim_probe::geom::norm(col(j)) - 1.0).abs() < 1e-4);
        }
    }
    // Frame 0 as the header text gives it.
    let m = &seq.frames[0].transforms["ProbeToTracker"].matrix;
    assert_eq!(&m[..4], &[0.231245, 0.951424, -0.203269, 172.641]);
    assert_eq!(seq.frames[0].timestamp, Some(215.102186));
    assert!(seq.frames.windows(2).all(|w| w[1].timestamp > w[0].timestamp));
    assert_eq!(seq.frame_pixels(20).unwrap().len(), 820 * 616);

    // Written back (zlib) and read again: the same pixels and every per-frame field.
    let out = tmp("seq.igs.mha");
    metaimage::write(&out, &seq.image, true).unwrap();
    let again = Sequence::read(&out).unwrap();
    assert_eq!(again.image.volume, seq.image.volume);
    assert_eq!(again.frames, seq.frames);
}

#[test]
fn plus_reconstruction_geometry() {
    let Some(p) = shared("plus/SpinePhantomFreehandReconstructed.mha") else { return };
    let v = read_volume(&p).unwrap();
    assert_eq!(v.dims, [147, 106, 104]);
    assert_eq!(v.spacing, [0.5; 3]);
    assert_eq!(v.origin, [-74.5217, 165.573, 29.072]);
    assert!(matches!(v.voxels, Voxels::U8(_)));
    assert!(v.voxels.len() == 147 * 106 * 104);
    // It holds real data: a fair share of non-zero voxels.
    let nz = v.to_u8().iter().filter(|&&x| x > 0).count();
    assert!(nz > v.len() / 10, "{nz} non-zero voxels");
}

fn rotated() -> [[f64; 3]; 3] {
    let r = sim_probe::Mat3::from_axis_angle([0.3, -0.2, 0.9], 0.4);
    [r.col(0), r.col(1), r.col(2)]
}

fn sample_volumes() -> Vec<Volume> {
    let dims = [7, 5, 3];
    let n: usize = 7 * 5 * 3;
    let vox = vec![
        Voxels::U8((0..n).map(|i| (i * 37 % 256) as u8).collect()),
        Voxels::I16((0..n).map(|i| (i as i16 - 50) * 311).collect()),
        Voxels::U16((0..n).map(|i| (i * 997) as u16).collect()),
        Voxels::F32((0..n).map(|i| (i as f32).sin() * 1e3).collect()),
        Voxels::F64((0..n).map(|i| (i as f64).cos() / 7.0).collect()),
        Voxels::I8((0..n).map(|i| (i as i64 - 60) as i8).collect()),
        Voxels::I32((0..n).map(|i| i as i32 * -100_003).collect()),
        Voxels::U32((0..n).map(|i| i as u32 * 4_000_037).collect()),
    ];
    vox.into_iter()
        .map(|voxels| Volume {
            dims,
            spacing: [0.5, 0.75, 1.25],
            origin: [-74.5, 165.5, 29.0],
            axes: rotated(),
            voxels,
        })
        .collect()
}

fn assert_same(a: &Volume, b: &Volume, tol: f64, what: &str) {
    assert_eq!(a.dims, b.dims, "{what}");
    assert_eq!(a.voxels, b.voxels, "{what}: voxels");
    for i in 0..3 {
        assert!((a.spacing[i] - b.spacing[i]).abs() <= tol, "{what}: spacing {:?} vs {:?}", a.spacing, b.spacing);
        assert!((a.origin[i] - b.origin[i]).abs() <= tol * 100.0, "{what}: origin {:?} vs {:?}", a.origin, b.origin);
        for d in 0..3 {
            assert!((a.axes[i][d] - b.axes[i][d]).abs() <= tol, "{what}: axes {:?} vs {:?}", a.axes, b.axes);
        }
    }
}

#[test]
fn every_format_round_trips_losslessly() {
    for (k, v) in sample_volumes().iter().enumerate() {
        for (name, compress, tol) in [
            ("v.mha", false, 1e-12),
            ("vz.mha", true, 1e-12),
            ("v.mhd", false, 1e-12),
            ("vz.mhd", true, 1e-12),
            ("v.nrrd", false, 1e-12),
            ("vz.nrrd", true, 1e-12),
            ("v.nhdr", false, 1e-12),
            ("vz.nhdr", true, 1e-12),
            // NIfTI stores geometry as f32.
            ("v.nii", false, 1e-6),
            ("v.nii.gz", false, 1e-6),
        ] {
            let p = tmp(&format!("{k}_{name}"));
            write_volume(&p, v, compress).unwrap();
            let back = read_volume(&p).unwrap_or_else(|e| panic!("{e}"));
            assert_same(v, &back, tol, &format!("{name} {:?}", v.voxels.element_type()));
            // A NIfTI written from what NIfTI read is bit-identical.
            if name.contains("nii") {
                let p2 = tmp(&format!("{k}_again_{name}"));
                write_volume(&p2, &back, false).unwrap();
                assert_eq!(read_volume(&p2).unwrap(), back);
            }
        }
    }
}

#[test]
fn metaimage_fields_survive_a_round_trip() {
    let v = sample_volumes().remove(0);
    let img = MetaImage {
        volume: v,
        fields: vec![("AnatomicalOrientation".into(), "RAI".into()), ("Kinds".into(), "domain domain list".into())],
    };
    let p = tmp("fields.mha");
    metaimage::write(&p, &img, true).unwrap();
    assert_eq!(metaimage::read(&p).unwrap(), img);
}

fn fault(p: &Path) -> (String, Fault) {
    let e = read_volume(p).expect_err("must fail");
    (e.to_string(), e.fault)
}

#[test]
fn bad_files_fail_clearly_naming_the_file_and_fault() {
    let v = sample_volumes().remove(1);
    for (name, compress) in [
        ("t.mha", false),
        ("tz.mha", true),
        ("t.nrrd", false),
        ("tz.nrrd", true),
        ("t.nii", false),
        ("t.nii.gz", false),
    ] {
        let p = tmp(name);
        write_volume(&p, &v, compress).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        for cut in [bytes.len() - 1, bytes.len() - 40, bytes.len() / 2, 200, 10, 0] {
            let q = tmp(&format!("cut_{cut}_{name}"));
            std::fs::write(&q, &bytes[..cut]).unwrap();
            let (msg, f) = fault(&q);
            assert!(msg.contains(q.to_str().unwrap()), "{msg}");
            assert!(
                matches!(f, Fault::Truncated { .. } | Fault::Header(_) | Fault::Decompress(_)),
                "{name} cut at {cut}: {msg}"
            );
        }
    }
    // A DimSize larger than the data.
    let p = tmp("dims.mha");
    write_volume(&p, &v, false).unwrap();
    let text = std::fs::read(&p).unwrap();
    let s = String::from_utf8_lossy(&text).replacen("DimSize = 7 5 3", "DimSize = 7 5 4", 1);
    let q = tmp("dims_bad.mha");
    std::fs::write(&q, s.as_bytes()).unwrap_or_default();
    let mut raw = text.clone();
    let at = text.windows(15).position(|w| w == b"DimSize = 7 5 3").unwrap();
    raw[at + 14] = b'4';
    std::fs::write(&q, &raw).unwrap();
    let (msg, f) = fault(&q);
    assert!(matches!(f, Fault::Truncated { .. }) && msg.contains("DimSize 7 5 4"), "{msg}");
    // A DimSize with the wrong number of values.
    let mut raw2 = text.clone();
    raw2[at + 13] = b' ';
    raw2[at + 14] = b' ';
    std::fs::write(&q, &raw2).unwrap();
    let (msg, _) = fault(&q);
    assert!(msg.contains("DimSize"), "{msg}");
    // Unsupported element type.
    let s = String::from_utf8_lossy(&text).replacen("MET_SHORT", "MET_STRING", 1);
    let mut raw3 = s.into_bytes();
    raw3.truncate(text.len() + 1);
    std::fs::write(&q, &raw3).unwrap();
    let (msg, f) = fault(&q);
    assert!(matches!(f, Fault::Unsupported(_)) && msg.contains("MET_STRING"), "{msg}");
    // Unknown extension, missing file, not-a-NIfTI.
    assert!(read_volume(Path::new("/tmp/x.png")).unwrap_err().to_string().contains("unknown extension"));
    assert!(read_volume(Path::new("/nonexistent/v.nrrd")).unwrap_err().to_string().contains("/nonexistent/v.nrrd"));
    let q = tmp("junk.nii");
    std::fs::write(&q, vec![7u8; 400]).unwrap();
    assert!(fault(&q).0.contains("sizeof_hdr"));
    // Corrupted zlib stream.
    let p = tmp("corrupt.mha");
    write_volume(&p, &sample_volumes().remove(4), true).unwrap();
    let mut raw = std::fs::read(&p).unwrap();
    let n = raw.len();
    for b in &mut raw[n - 200..n - 100] {
        *b ^= 0x5a;
    }
    std::fs::write(&p, &raw).unwrap();
    let (msg, f) = fault(&p);
    assert!(matches!(f, Fault::Decompress(_) | Fault::Truncated { .. }), "{msg}");
}
