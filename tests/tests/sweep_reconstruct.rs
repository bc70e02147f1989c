//! Sweep → reconstruct → a new virtual patient: `sononav sweep` drives the simulated iiwa
//! (sim_probe in robot mode + impedance_command, over loopback DDS) in a raster over the small
//! phantom and records a bag; `sononav reconstruct --bag` turns it into a volume; slicing that
//! volume at the ground-truth views matches slicing the original phantom (SSIM ≥ 0.7).

use sim_probe::phantom::ViewsFile;
use sim_probe::{ImagingParams, Slicer, StdView};
use sononav_integration_tests::{Reap, loopback_env, workspace_bin};
use std::process::{Command, Stdio};

const DOMAIN: u16 = 76;

#[test]
fn a_robotic_sweep_reconstructs_into_a_patient_whose_views_match_the_original() {
    let dir = std::env::temp_dir().join(format!("sweep_reconstruct_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let ph = dir.join("phantom");
    let st = Command::new(workspace_bin("sononav"))
        .args(["phantom", "--size", "small", "--out"])
        .arg(&ph)
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(st.success());
    let vol = ph.join("phantom.mha");
    let views: ViewsFile = serde_yaml::from_str(&std::fs::read_to_string(ph.join("views.yaml")).unwrap()).unwrap();
    let poses: Vec<_> = views.views.values().map(|e| e.to_pose().unwrap()).collect();
    let lo = |a: usize| poses.iter().map(|p| p.translation[a]).fold(f64::MAX, f64::min);
    let hi = |a: usize| poses.iter().map(|p| p.translation[a]).fold(f64::MIN, f64::max);

    let node = |bin: &str, params: &[String]| {
        let mut args = vec!["--ros-args".to_string()];
        for p in params {
            args.extend(["-p".to_string(), p.clone()]);
        }
        Reap(
            Command::new(workspace_bin(bin))
                .envs(loopback_env(DOMAIN))
                .args(&args)
                .stdout(Stdio::null())
                .stderr(std::fs::File::create(dir.join(format!("{bin}.log"))).unwrap())
                .spawn()
                .unwrap(),
        )
    };
    let _sim = node("sim_probe", &["mode:=robot".into(), format!("volume:={}", vol.display())]);
    let _cmd = node("impedance_command", &["guard.max_step_m:=0.15".into()]);

    let bag = dir.join("sweep.mcap");
    let (x0, x1) = (lo(0) - 0.03, hi(0) + 0.03);
    let (y0, y1) = (lo(1) - 0.045, hi(1) + 0.045);
    let out = Command::new(workspace_bin("sononav"))
        .envs(loopback_env(DOMAIN))
        .args(["sweep", "--volume"])
        .arg(&vol)
        .args(["--x", &x0.to_string(), &x1.to_string(), "--y", &y0.to_string(), &y1.to_string()])
        .args(["--lane-mm", "50", "--step-mm", "1", "-o"])
        .arg(&bag)
        .output()
        .unwrap();
    let said = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "sononav sweep failed:\n{said}");
    assert!(said.contains("recorded"), "{said}");

    let recon = dir.join("recon.mha");
    let out = Command::new(workspace_bin("sononav"))
        .args(["reconstruct", "--bag"])
        .arg(&bag)
        .args(["--spacing", "1", "--out"])
        .arg(&recon)
        .output()
        .unwrap();
    let said = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "sononav reconstruct failed:\n{said}");

    let original = sim_probe::io::read_volume(&vol).unwrap();
    let rebuilt = sim_probe::io::read_volume(&recon).unwrap();
    let (so, sr) = (Slicer::new(&original), Slicer::new(&rebuilt));
    let p = ImagingParams::default();
    for v in [StdView::Psl, StdView::Psap, StdView::Tsp] {
        let pose = views.views[&v].to_pose().unwrap();
        let s = sim_probe::ssim::ssim(&sr.slice(&pose, &p), &so.slice(&pose, &p), p.width, p.height);
        eprintln!("{}: SSIM {s:.3} (rebuilt vs original)", v.name());
        assert!(s >= 0.7, "{}: SSIM {s:.3} < 0.7\n{said}", v.name());
    }
    let _ = std::fs::remove_dir_all(&dir);
}
