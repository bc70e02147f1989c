//! Decompression bombs, one per compressed format (MetaImage zlib, NRRD gzip, NIfTI gzip): a
//! file of about a kilobyte whose header claims terabytes, or gigabytes its compressed bytes
//! can never inflate to, is refused with a clear error before anything large is allocated —
//! the process's peak memory does not grow by more than a few MiB. (One test in this binary,
//! so the peak it reads is its own.)

use sim_probe::io::{read_volume, write_volume};
use sim_probe::volume::{Volume, Voxels};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

fn peak_rss_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines().find(|l| l.starts_with("VmHWM:"))?.split_whitespace().nth(1)?.parse().ok()
}

fn small(dir: &Path, name: &str) -> PathBuf {
    let v =
        Volume::new([8, 8, 8], [1.0; 3], [0.0; 3], Voxels::U8((0..512).map(|i| (i % 251) as u8).collect())).unwrap();
    let p = dir.join(name);
    write_volume(&p, &v, true).unwrap();
    p
}

/// Replaces `from` by `to` in the file's bytes (its text header).
fn patch(p: &Path, from: &str, to: &str) -> PathBuf {
    let b = std::fs::read(p).unwrap();
    let i = b.windows(from.len()).position(|w| w == from.as_bytes()).unwrap_or_else(|| panic!("{from:?} in {p:?}"));
    let mut out = b[..i].to_vec();
    out.extend_from_slice(to.as_bytes());
    out.extend_from_slice(&b[i + from.len()..]);
    let q = p.with_file_name(format!("bomb_{}_{}", to.len(), p.file_name().unwrap().to_string_lossy()));
    std::fs::write(&q, out).unwrap();
    q
}

/// A .nii.gz whose header says dims `d` (uint8), recompressed.
fn nifti_claiming(src: &Path, d: [i16; 3]) -> PathBuf {
    let mut raw = vec![];
    flate2::read::MultiGzDecoder::new(std::fs::File::open(src).unwrap()).read_to_end(&mut raw).unwrap();
    for (a, v) in d.iter().enumerate() {
        raw[42 + 2 * a..44 + 2 * a].copy_from_slice(&v.to_le_bytes());
    }
    let q = src.with_file_name(format!("bomb_{}_{}_{}.nii.gz", d[0], d[1], d[2]));
    let mut e = flate2::write::GzEncoder::new(std::fs::File::create(&q).unwrap(), flate2::Compression::default());
    e.write_all(&raw).unwrap();
    e.finish().unwrap();
    q
}

#[test]
fn small_files_that_claim_huge_volumes_are_refused_within_bounded_memory() {
    let dir = std::env::temp_dir().join(format!("hostile_files_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (mha, nrrd, nii) = (small(&dir, "v.mha"), small(&dir, "v.nrrd"), small(&dir, "v.nii.gz"));
    for p in [&mha, &nrrd, &nii] {
        assert!(read_volume(p).is_ok(), "{p:?} reads back");
    }
    let before = peak_rss_kib();
    let cases = [
        // Terabytes: over the 4 GiB cap on what a header may declare.
        (patch(&mha, "DimSize = 8 8 8", "DimSize = 100000 100000 100000"), "declare more than"),
        (patch(&nrrd, "sizes: 8 8 8", "sizes: 100000 100000 100000"), "declare more than"),
        (nifti_claiming(&nii, [30000, 30000, 30000]), "declare more than"),
        // 0.9 TB: once under the old 1 TiB cap, and reserved up front (the process aborted).
        (patch(&mha, "DimSize = 8 8 8", "DimSize = 10000 10000 9000"), "declare more than"),
        // 1 GB from a few hundred compressed bytes: deflate cannot expand that much.
        (patch(&mha, "DimSize = 8 8 8", "DimSize = 1000 1000 1000"), "inflate to at most"),
        (patch(&nrrd, "sizes: 8 8 8", "sizes: 1000 1000 1000"), "inflate to at most"),
        (nifti_claiming(&nii, [1000, 1000, 1000]), "inflate to at most"),
        // Plausible sizes whose data is simply not there: truncated.
        (patch(&mha, "DimSize = 8 8 8", "DimSize = 8 8 64"), "truncated"),
        (patch(&nrrd, "sizes: 8 8 8", "sizes: 8 8 64"), "truncated"),
        (nifti_claiming(&nii, [8, 8, 64]), "truncated"),
    ];
    for (p, want) in &cases {
        let size = std::fs::metadata(p).unwrap().len();
        assert!(size < 2048, "{p:?} is {size} bytes");
        let t = std::time::Instant::now();
        let e = read_volume(p).expect_err("a bomb must not read");
        let msg = e.to_string();
        assert!(msg.contains(want), "{p:?}: {msg}");
        assert!(msg.contains(&*p.file_name().unwrap().to_string_lossy()), "the error names the file: {msg}");
        assert!(t.elapsed().as_millis() < 500, "{p:?} took {:?}", t.elapsed());
    }
    if let (Some(a), Some(b)) = (before, peak_rss_kib()) {
        assert!(b - a < 16 * 1024, "peak memory grew by {} KiB reading the bombs", b - a);
        eprintln!("peak memory before {a} KiB, after {b} KiB");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
