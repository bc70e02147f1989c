//! sim_probe::ssim against scikit-image's `structural_similarity` (an independent
//! implementation) on real ultrasound images from ../shared/data.

use sim_probe::io::metaimage::Sequence;
use sononav_msgs::testdata::shared;
use std::path::{Path, PathBuf};

fn python() -> Option<PathBuf> {
    let py = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/bin/python");
    let ok = std::process::Command::new(&py).args(["-c", "import skimage"]).output().is_ok_and(|o| o.status.success());
    if ok {
        return Some(py);
    }
    let msg = "scikit-image is not in .venv (launch_scripts/setup.sh installs it)";
    assert!(std::env::var_os("CI").is_none(), "{msg}; CI is set, so this is a failure");
    eprintln!("SKIPPED: {msg}");
    None
}

/// Our SSIM and skimage's for each pair of `w × h` images.
fn compare(pairs: &[(Vec<u8>, Vec<u8>)], w: usize, h: usize, py: &Path, tag: &str) {
    let dir = std::env::temp_dir().join(format!("ssim_ref_{tag}_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut args = vec![w.to_string(), h.to_string()];
    for (k, (a, b)) in pairs.iter().enumerate() {
        for (n, img) in [("a", a), ("b", b)] {
            let f = dir.join(format!("{k}{n}.raw"));
            std::fs::write(&f, img).unwrap();
            args.push(f.display().to_string());
        }
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../launch_scripts/ssim_reference.py");
    let out = std::process::Command::new(py).arg(script).args(&args).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let theirs: Vec<f64> = String::from_utf8(out.stdout).unwrap().lines().map(|l| l.parse().unwrap()).collect();
    assert_eq!(theirs.len(), pairs.len());
    for ((a, b), t) in pairs.iter().zip(theirs) {
        let ours = sim_probe::ssim::ssim(a, b, w, h);
        eprintln!("{tag}: ours {ours:.12} skimage {t:.12}");
        assert!((ours - t).abs() < 1e-6, "{tag}: {ours} vs skimage {t}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn ssim_matches_scikit_image_on_real_plus_frames() {
    let Some(p) = shared("plus/SpinePhantomFreehand.igs.mha") else { return };
    let Some(py) = python() else { return };
    let seq = Sequence::read(&p).unwrap();
    let (w, h) = (seq.width(), seq.height());
    let f = |i| seq.frame_pixels(i).unwrap();
    // Neighbouring frames (similar), distant frames (less so), and a frame with itself (1).
    let pairs = vec![(f(0), f(1)), (f(0), f(20)), (f(10), f(12)), (f(5), f(5))];
    compare(&pairs, w, h, &py, "plus");
}

#[test]
fn ssim_matches_scikit_image_on_the_real_neck_image() {
    let Some(p) = shared("confidence_map/neck_input.png") else { return };
    let Some(py) = python() else { return };
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&p).unwrap()));
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size()];
    let info = r.next_frame(&mut buf).unwrap();
    assert_eq!((info.color_type, info.bit_depth), (png::ColorType::Grayscale, png::BitDepth::Eight));
    let (w, h) = (info.width as usize, info.height as usize);
    let img = buf[..w * h].to_vec();
    // Against a 2-px shifted copy and a gain-changed copy of itself.
    let shifted: Vec<u8> =
        (0..h).flat_map(|r| (0..w).map(move |c| (r, c))).map(|(r, c)| img[r * w + c.saturating_sub(2)]).collect();
    let gained: Vec<u8> = img.iter().map(|&v| ((v as f64) * 0.8 + 10.0).round() as u8).collect();
    compare(&[(img.clone(), shifted), (img, gained)], w, h, &py, "neck");
}
