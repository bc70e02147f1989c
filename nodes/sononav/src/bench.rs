//! `sononav bench …`: performance figures as ratios against a baseline run in the same command.

use anyhow::bail;
use confidence_map::{ConfidenceSolver, Ordering, Params, npy};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// A deterministic B-mode-like test image: speckle, a bright curved reflector with an
/// acoustic shadow under its middle, and depth attenuation (values 0–255).
pub fn synthetic_bmode(h: usize, w: usize, seed: u64) -> Vec<f64> {
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut rnd = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut img = vec![0.0; h * w];
    for r in 0..h {
        for c in 0..w {
            let depth = r as f64 / h as f64;
            let u = (c as f64 / w as f64 - 0.5) * 2.0;
            let surface = 0.45 + 0.1 * u * u;
            let speckle = -rnd().max(1e-12).ln(); // Rayleigh-ish intensity
            let mut v = 90.0 * speckle * (1.0 - 0.5 * depth);
            if (depth - surface).abs() < 0.015 && u.abs() < 0.6 {
                v = 250.0;
            } else if depth > surface && u.abs() < 0.5 {
                v *= 0.05;
            }
            img[r * w + c] = v.clamp(0.0, 255.0).round();
        }
    }
    img
}

struct Timing {
    min_ms: f64,
    median_ms: f64,
}

fn time_it(reps: usize, mut f: impl FnMut()) -> Timing {
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    Timing { min_ms: t[0], median_ms: t[t.len() / 2] }
}

fn venv_python() -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    root.join(".venv/bin/python")
}

/// Ensures MONAI (and scipy) are importable by the project venv's Python; installs them if not.
fn ensure_monai(py: &Path) -> anyhow::Result<()> {
    if !py.exists() {
        bail!("{} not found: run launch_scripts/setup.sh first", py.display());
    }
    let ok = Command::new(py).args(["-c", "import monai, scipy"]).output().is_ok_and(|o| o.status.success());
    if ok {
        return Ok(());
    }
    eprintln!("[bench] installing monai and scipy into the venv (one-off)");
    let st = Command::new(py).args(["-m", "pip", "install", "--quiet", "monai>=1.4", "scipy"]).status()?;
    if !st.success() {
        bail!("pip could not install monai into {}", py.display());
    }
    Ok(())
}

pub fn confidence(sizes: &[usize], reps: usize, params: Params, with_monai: bool) -> anyhow::Result<()> {
    let dir = std::env::temp_dir().join(format!("sononav-bench-confidence-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    println!(
        "confidence map, exact, one core (α={}, β={}, γ={}), {reps} runs each",
        params.alpha, params.beta, params.gamma
    );
    let mut rows = vec![];
    let mut fast_rows = vec![];
    let mut batch_rows = vec![];
    let mut inputs = vec![];
    for &n in sizes {
        let img = synthetic_bmode(n, n, 7);
        let t0 = Instant::now();
        let mut solver = ConfidenceSolver::new(n, n)?;
        let symbolic_ms = t0.elapsed().as_secs_f64() * 1e3;
        let mut out = vec![0.0; n * n];
        solver.compute_into(&img, &params, &mut out)?;
        let ours = time_it(reps, || solver.compute_into(&img, &params, &mut out).expect("valid image"));
        let mut amd = ConfidenceSolver::with_ordering(n, n, Ordering::Amd)?;
        let mut out_amd = vec![0.0; n * n];
        let t_amd = time_it(reps.min(20), || amd.compute_into(&img, &params, &mut out_amd).expect("valid image"));
        let mut fast = confidence_map::fast::FastConfidence::new(n, n, 2)?;
        let mut out_fast = vec![0.0; n * n];
        let t_fast = time_it(reps, || fast.compute_into(&img, &params, &mut out_fast).expect("valid image"));
        let fast_err = out_fast.iter().zip(&out).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        let fast_mean = out_fast.iter().zip(&out).map(|(a, b)| (a - b).abs()).sum::<f64>() / (n * n) as f64;
        fast_rows.push((t_fast.median_ms, fast_err, fast_mean));
        batch_rows.extend(batch_rows_of(n, &mut solver, &params, reps)?);
        let path = dir.join(format!("img{n}.npy"));
        npy::write_f64(std::fs::File::create(&path)?, n, n, &img)?;
        inputs.push(path.clone());
        rows.push((n, symbolic_ms, ours, t_amd, out, path, solver.factor_nnz(), amd.factor_nnz()));
    }

    let (monai, monai_note) = if with_monai { run_monai(&params, reps, &inputs) } else { Default::default() };

    println!();
    println!(
        "| size | ours ms (min / median) | symbolic ms (once per size) | AMD ordering ms (median) | factor nnz ND / AMD | MONAI ms (median) | MONAI / ours | max abs diff |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for (n, sym, ours, amd, map, path, nnz_nd, nnz_amd) in &rows {
        let key = path.display().to_string();
        let (m_med, ratio, diff) = match monai.get(&key) {
            Some((_, med, _)) => {
                let theirs = npy::read(std::fs::File::open(key.replace(".npy", ".monai.npy"))?)?;
                let d = map.iter().zip(&theirs.data).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                (format!("{med:.1}"), format!("{:.1}×", med / ours.median_ms), format!("{d:.1e}"))
            }
            None => ("–".into(), "–".into(), "–".into()),
        };
        println!(
            "| {n}×{n} | {:.2} / {:.2} | {sym:.1} | {:.2} | {nnz_nd} / {nnz_amd} | {m_med} | {ratio} | {diff} |",
            ours.min_ms, ours.median_ms, amd.median_ms
        );
    }
    println!("\nreduced-accuracy mode (exact map of the 2× box-downsampled image, bilinear upsampling):\n");
    println!("| size | fast ×2 ms (median) | exact / fast | max abs error vs exact | mean abs error |");
    println!("|---|---|---|---|---|");
    for ((n, _, ours, ..), (ms, max, mean)) in rows.iter().zip(&fast_rows) {
        println!("| {n}×{n} | {ms:.2} | {:.1}× | {max:.3} | {mean:.4} |", ours.median_ms / ms);
    }
    println!("\nbatched exact maps (one different image per lane, `confidence_map::batch`, per map):\n");
    println!("| size | kernel | one at a time ms (median) | batched ms (median) | one / batched | max abs diff |");
    println!("|---|---|---|---|---|---|");
    for (n, kernel, one, b, d) in &batch_rows {
        println!("| {n}×{n} | {kernel} | {one:.2} | {b:.2} | {:.2}× | {d:.1e} |", one / b);
    }
    if let Some((_, _, v)) = monai.values().next() {
        println!(
            "\nbaseline: MONAI {v} UltrasoundConfidenceMapTransform (mode B, sink all, scipy spsolve), single thread, same images"
        );
    }
    if !monai_note.is_empty() {
        println!("\n{monai_note}");
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// (size, kernel, one at a time ms, batched ms, largest difference).
type BatchRow = (usize, &'static str, f64, f64, f64);

/// Per lane kernel this CPU has: different images, one per lane, one at a time and then as one
/// batch (ms per map), and the largest difference between the two.
fn batch_rows_of(
    n: usize,
    solver: &mut ConfidenceSolver,
    params: &Params,
    reps: usize,
) -> anyhow::Result<Vec<BatchRow>> {
    let mut rows = vec![];
    let mut batch = confidence_map::batch::BatchSolver::new(n, n)?;
    let mut kernels = confidence_map::batch::available_lanes();
    if kernels.is_empty() {
        kernels.push(0); // no lane kernel: the fallback, one image at a time
    }
    for want in kernels {
        if !batch.use_lanes(want) {
            batch.force_one_at_a_time();
        }
        let lanes = batch.lanes();
        let imgs: Vec<Vec<f64>> = (0..lanes as u64).map(|s| synthetic_bmode(n, n, 7 + s)).collect();
        let mut singles = vec![vec![0.0; n * n]; lanes];
        let t_one = time_it(reps, || {
            for (img, o) in imgs.iter().zip(singles.iter_mut()) {
                solver.compute_into(img, params, o).expect("valid image");
            }
        });
        let mut outs = vec![vec![0.0; n * n]; lanes];
        let refs: Vec<&[f64]> = imgs.iter().map(|v| v.as_slice()).collect();
        let t_batch = time_it(reps, || {
            let mut o: Vec<&mut [f64]> = outs.iter_mut().map(|v| v.as_mut_slice()).collect();
            for r in batch.compute_into(&refs, params, &mut o) {
                r.expect("valid image");
            }
        });
        let batch_diff = outs
            .iter()
            .zip(&singles)
            .flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs()))
            .fold(0.0, f64::max);
        rows.push((
            n,
            batch.kernel_name(),
            t_one.median_ms / lanes as f64,
            t_batch.median_ms / lanes as f64,
            batch_diff,
        ));
    }
    Ok(rows)
}

/// MONAI's maps of the same images (median ms and version per input), or why it did not run.
fn run_monai(
    params: &Params,
    reps: usize,
    inputs: &[std::path::PathBuf],
) -> (std::collections::HashMap<String, (f64, f64, String)>, String) {
    let mut monai: std::collections::HashMap<String, (f64, f64, String)> = Default::default();
    let mut monai_note = String::new();
    let py = venv_python();
    match ensure_monai(&py) {
        Err(e) => monai_note = format!("MONAI not run: {e:#}"),
        Ok(()) => {
            let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../launch_scripts/monai_confidence.py");
            let out = Command::new(&py)
                .arg(&script)
                .args([params.alpha.to_string(), params.beta.to_string(), params.gamma.to_string()])
                .arg(reps.min(10).to_string())
                .args(inputs)
                .output();
            match out {
                Err(e) => monai_note = format!("MONAI not run: {e}"),
                Ok(out) => {
                    if !out.status.success() {
                        monai_note = format!("MONAI failed: {}", String::from_utf8_lossy(&out.stderr).trim());
                    }
                    for line in String::from_utf8_lossy(&out.stdout).lines() {
                        if let [input, min, median, version] = line.split('\t').collect::<Vec<_>>()[..] {
                            let ms = |s: &str| s.parse().unwrap_or(f64::NAN);
                            monai.insert(input.to_string(), (ms(min), ms(median), version.to_string()));
                        }
                    }
                }
            }
        }
    }
    (monai, monai_note)
}

/// Bag write and read throughput on 150×150 mono8 images, against writing and reading the
/// same CDR payloads as one plain file (the I/O floor) in the same run.
pub fn bag(frames: usize) -> anyhow::Result<()> {
    use sononav_msgs::builtin_interfaces::Time;
    use sononav_msgs::sensor_msgs::Image;
    use sononav_msgs::std_msgs::Header;
    use std::io::{Read, Write};
    let dir = std::env::temp_dir().join(format!("sononav-bench-bag-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let payloads: Vec<(u64, Vec<u8>)> = (0..frames)
        .map(|i| {
            let t = 1_700_000_000_000_000_000u64 + i as u64 * 33_333_333;
            let img = synthetic_bmode(150, 150, i as u64);
            let px: Vec<u8> = img.iter().map(|&v| v as u8).collect();
            let msg = Image::mono8(Header::new(Time::from_nanos(t as i64), "probe"), 150, 150, px);
            (t, sononav_msgs::encode(&msg).expect("encodable"))
        })
        .collect();
    let mb = payloads.iter().map(|(_, p)| p.len()).sum::<usize>() as f64 / 1e6;

    let plain = dir.join("plain.bin");
    let t0 = Instant::now();
    {
        let mut f = std::io::BufWriter::new(std::fs::File::create(&plain)?);
        for (_, p) in &payloads {
            f.write_all(&(p.len() as u32).to_le_bytes())?;
            f.write_all(p)?;
        }
        f.into_inner()?.sync_all()?;
    }
    let plain_w = t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    let mut buf = Vec::new();
    std::fs::File::open(&plain)?.read_to_end(&mut buf)?;
    let plain_r = t0.elapsed().as_secs_f64();

    let bagp = dir.join("bench.mcap");
    let t0 = Instant::now();
    {
        let mut w = sononav_bag::BagWriter::create(&bagp)?;
        w.add_topic_for::<Image>("/us/image", &sononav_bag::qos_yaml(false, 5))?;
        for (t, p) in &payloads {
            w.write_raw("/us/image", *t, *t, p)?;
        }
        w.finish()?;
    }
    let bag_w = t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    let r = sononav_bag::read(&bagp)?;
    let bag_r = t0.elapsed().as_secs_f64();
    if r.messages.len() != frames || r.damage.is_some() {
        bail!("read back {} of {frames} messages ({:?})", r.messages.len(), r.damage);
    }
    let size = std::fs::metadata(&bagp)?.len() as f64 / 1e6;
    println!("bag throughput, {frames} images of 150×150 mono8 ({mb:.1} MB of CDR), zstd chunks\n");
    println!("| | MB/s (of CDR payload) | plain-file baseline MB/s | bag / baseline |");
    println!("|---|---|---|---|");
    println!("| write | {:.0} | {:.0} | {:.2} |", mb / bag_w, mb / plain_w, plain_w / bag_w);
    println!("| read (incl. decompression) | {:.0} | {:.0} | {:.2} |", mb / bag_r, mb / plain_r, plain_r / bag_r);
    println!("\nbag file {size:.1} MB ({:.0} % of the payload)", 100.0 * size / mb);
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// Slices per second: the slicer as chosen for this CPU, its AVX2 cell kernel, the bricked
/// AVX2 kernel, the scalar path and the straightforward per-pixel implementation, on the same
/// poses: a random walk of the 10 actions from the PSL view (what the RL environment does) and
/// random poses over the patient.
pub fn slice(n: usize, small: bool, model: sim_probe::PhantomModel) -> anyhow::Result<()> {
    use sim_probe::phantom::{Phantom, PhantomSize, PhantomSpec, perturb};
    use sim_probe::{Action, ImagingParams, ProbeKinematics, Slicer, imaging::slice_reference, noise::Rng};
    let size = if small { PhantomSize::Small } else { PhantomSize::Full };
    eprintln!("generating the {size:?} {model:?} phantom …");
    let spec = PhantomSpec { size, model, ..Default::default() };
    // A small patient is made in seconds; only full ones are worth the cache.
    let ph = if small {
        Phantom::generate(&spec)
    } else {
        Phantom::generate_cached(&spec, std::path::Path::new("data/cache"))
    }
    .map_err(anyhow::Error::msg)?;
    eprintln!("volume {:?} voxels", ph.volume.dims);
    let params = ImagingParams::default();
    let kin = ProbeKinematics::new(ph.skin.clone());
    let fast = Slicer::new(&ph.volume);
    let avx2 = fast.clone().without_avx512();
    let bricked = fast.clone().bricked();
    let scalar = fast.clone().without_simd();
    let mut rng = Rng::new(11);
    let start = ph.view(sim_probe::StdView::Psl);
    let mut p = start;
    let walk: Vec<_> = (0..1024)
        .map(|_| {
            let a = Action::ALL[(rng.next_u64() % 10) as usize];
            p = kin.apply(&p, a, 0.002, 2f64.to_radians()).0;
            p
        })
        .collect();
    let random: Vec<_> = (0..1024)
        .map(|_| perturb(&kin, &start, rng.range(0.0, 0.04), rng.range(0.0, 25f64.to_radians()), &mut rng))
        .collect();
    let mut out = vec![0u8; params.width * params.height];
    let rate = |poses: &[sim_probe::Pose], s: &Slicer, k: usize, out: &mut Vec<u8>| {
        let t = Instant::now();
        let mut check = 0u64;
        for i in 0..k {
            s.slice_into(&poses[i % poses.len()], &params, out);
            check = check.wrapping_add(out[i % out.len()] as u64);
        }
        std::hint::black_box(check);
        k as f64 / t.elapsed().as_secs_f64()
    };
    // The three implementations agree (±1 grey level from f32 vs f64 rounding).
    for q in walk.iter().take(16) {
        let (a, b) = (fast.slice(q, &params), slice_reference(&ph.volume, q, &params));
        let worst = a.iter().zip(&b).map(|(x, y)| (*x as i32 - *y as i32).abs()).max().unwrap_or(0);
        if worst > 1 {
            bail!("fast slicer differs from the reference by {worst} grey levels");
        }
    }
    let reference = |poses: &[sim_probe::Pose], k: usize| {
        let t = Instant::now();
        for q in poses.iter().cycle().take(k) {
            std::hint::black_box(slice_reference(&ph.volume, q, &params));
        }
        k as f64 / t.elapsed().as_secs_f64()
    };
    let nref = (n / 20).clamp(50, 2000);
    println!(
        "150×150 slices/s, one core ({} volume {:?}, {:?} path)",
        if small { "small" } else { "full" },
        ph.volume.dims,
        fast.path()
    );
    println!(
        "{:<14} {:>12} {:>12} {:>12} {:>12} {:>12} {:>9} {:>9}",
        "poses", "sononav", "AVX2 cells", "AVX2 bricks", "scalar path", "per-pixel", "ratio", "vs bricks"
    );
    for (name, poses) in [("action walk", &walk), ("random", &random)] {
        let f = rate(poses, &fast, n, &mut out);
        let a = rate(poses, &avx2, n / 2, &mut out);
        let b = rate(poses, &bricked, n / 2, &mut out);
        let s = rate(poses, &scalar, n / 4, &mut out);
        let r = reference(poses, nref);
        println!("{name:<14} {f:>12.0} {a:>12.0} {b:>12.0} {s:>12.0} {r:>12.0} {:>8.1}× {:>8.2}×", f / r, f / b);
    }
    Ok(())
}

/// Reconstruction frames/s on PLUS's tracked spine sequence (820×616 frames, its settings),
/// against the per-pixel reference implementation on the same frames and grid.
pub fn reconstruct(reps: usize) -> anyhow::Result<()> {
    use sim_probe::reconstruct::{
        Interpolation, PlusConfig, ReconConfig, output_grid, plus_frames, reconstruct_into, reconstruct_reference,
    };
    let base = std::env::var_os("SONONAV_SHARED_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data")));
    let seq_path = base.join("plus/SpinePhantomFreehand.igs.mha");
    let xml = base.join("plus/PlusDeviceSet_SpinePhantomFreehandReconstructionOnly.xml");
    if !seq_path.exists() {
        anyhow::bail!("{} is absent (set SONONAV_SHARED_DATA to the shared data folder)", seq_path.display());
    }
    let seq = sim_probe::io::metaimage::Sequence::read(&seq_path)?;
    let plus = PlusConfig::parse(&std::fs::read_to_string(&xml)?, "Probe")?;
    let pixels = seq.image.volume.to_u8();
    let frames = plus_frames(&seq, &pixels, &plus.image_to_probe, "Probe", "Reference")?;
    let (origin, dims) = output_grid(&frames, &plus.recon)?;
    let n = frames.len() as f64;
    let time = |f: &mut dyn FnMut()| {
        let mut v: Vec<f64> = (0..reps.max(1))
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64()
            })
            .collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let paste = ReconConfig { stick_length: 0, ..plus.recon.clone() };
    let nearest = ReconConfig { interpolation: Interpolation::Nearest, ..paste.clone() };
    let t_lin = time(&mut || {
        std::hint::black_box(reconstruct_into(&frames, &paste, origin, dims).unwrap());
    });
    let t_nn = time(&mut || {
        std::hint::black_box(reconstruct_into(&frames, &nearest, origin, dims).unwrap());
    });
    let t_full = time(&mut || {
        std::hint::black_box(reconstruct_into(&frames, &plus.recon, origin, dims).unwrap());
    });
    let t_ref = time(&mut || {
        std::hint::black_box(reconstruct_reference(&frames, plus.recon.spacing, origin, dims));
    });
    println!(
        "{} frames of {}×{} into {:?} voxels at {:?} mm, one thread, median of {reps}:",
        frames.len(),
        seq.width(),
        seq.height(),
        dims,
        plus.recon.spacing
    );
    println!("| path | frames/s | ms per frame | vs per-pixel reference |");
    println!("|---|---|---|---|");
    for (name, t) in [
        ("linear splat (PLUS's setting), no hole filling", t_lin),
        ("nearest neighbour", t_nn),
        ("linear + stick hole filling (whole reconstruction)", t_full),
        ("baseline: per-pixel full transform, f64", t_ref),
    ] {
        println!("| {name} | {:.1} | {:.1} | {:.2}× |", n / t, 1e3 * t / n, t_ref / t);
    }
    Ok(())
}

/// One v2 virtual patient on one thread, phase by phase, beside the v1 phantom's generation
/// and PLUS's linear-splat reconstruction of the same frames (the baselines).
pub fn phantom(small: bool) -> anyhow::Result<()> {
    use sim_probe::phantom::{Phantom, PhantomModel, PhantomSize, PhantomSpec};
    use sim_probe::reconstruct::{ReconConfig, TrackedFrame, reconstruct_into};
    use sim_probe::v2;
    let size = if small { PhantomSize::Small } else { PhantomSize::Full };
    let spec = PhantomSpec { size, model: PhantomModel::V2, ..Default::default() };
    let t = Instant::now();
    let body = v2::body(&spec);
    let (dims, sp) = v2::grid(size);
    let labels = v2::anatomy::Labels::rasterise(&body, dims, sp, v2::ORIGIN_MM);
    let t_raster = t.elapsed().as_secs_f64();
    let plan = v2::SweepPlan::for_size(size);
    let t = Instant::now();
    let frames = v2::sweep(&body, &labels, &plan, 1);
    let t_sweep = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let vol = v2::reconstruct_sweep(&frames, &plan, v2::ORIGIN_MM, dims, sp).map_err(anyhow::Error::msg)?;
    let t_sdw = t.elapsed().as_secs_f64();
    std::hint::black_box(&vol);
    let (w, h) = plan.frame_size();
    let mats: Vec<_> = frames.iter().map(|(p, _)| v2::image_to_world(p, w, plan.pixel)).collect();
    let tracked: Vec<TrackedFrame> = frames
        .iter()
        .zip(&mats)
        .map(|((_, img), m)| TrackedFrame { pixels: img, width: w, height: h, image_to_reference: *m })
        .collect();
    let linear = ReconConfig { spacing: [sp; 3], fan: Some(plan.fan()), ..ReconConfig::default() };
    let t = Instant::now();
    std::hint::black_box(reconstruct_into(&tracked, &linear, v2::ORIGIN_MM, dims)?);
    let t_lin = t.elapsed().as_secs_f64();
    let t = Instant::now();
    std::hint::black_box(Phantom::generate(&PhantomSpec { size, ..Default::default() }).map_err(anyhow::Error::msg)?);
    let t_v1 = t.elapsed().as_secs_f64();
    let total = t_raster + t_sweep + t_sdw;
    println!(
        "v2 patient ({:?} voxels, {} frames of {w}×{h} at {} mm, {} beams × {} samples), one thread:",
        dims,
        frames.len(),
        plan.pixel,
        plan.probe.lines,
        plan.probe.samples()
    );
    println!("| phase | s | share |");
    println!("|---|---|---|");
    for (name, s) in [
        ("anatomy raster", t_raster),
        ("sweep (B-mode + scan conversion)", t_sweep),
        ("reconstruction, squared-distance weights", t_sdw),
    ] {
        println!("| {name} | {s:.1} | {:.0} % |", 100.0 * s / total);
    }
    println!("| **total (target ≤ 60 s full size)** | **{total:.1}** | |");
    println!("| baseline: the same frames, PLUS's linear splat | {t_lin:.1} | SDW {:.2}× its time |", t_sdw / t_lin);
    println!("| baseline: v1 phantom, all cores | {t_v1:.1} | v2 {:.1}× its time |", total / t_v1);
    Ok(())
}
