//! `sononav phantom --realism | --look-alikes | --benchmark`: the v2 virtual patients' reports
//! and the cached v2 benchmark.

use anyhow::{Context, bail};
use indicatif::{ProgressBar, ProgressStyle};
use sim_probe::benchmark::{Split, volumes_of};
use sim_probe::phantom::{Phantom, PhantomModel, PhantomSize, PhantomSpec, median};
use sim_probe::preview::write_gray;
use sim_probe::realism::{ImageStats, column_mask, image_stats, median_stats};
use sim_probe::reconstruct::PlusConfig;
use sim_probe::v2::{self, anatomy::Labels};
use sim_probe::{ImagingParams, ProbeKinematics, Slicer, StdView};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn bar(n: usize, what: &str) -> ProgressBar {
    let b = ProgressBar::new(n as u64);
    b.set_style(
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} {elapsed}").expect("template").progress_chars("=> "),
    );
    b.set_message(what.to_string());
    b
}

fn shared_data() -> PathBuf {
    std::env::var_os("SONONAV_SHARED_DATA").map(PathBuf::from).unwrap_or_else(|| PathBuf::from("../shared/data"))
}

/// Real tracked frames: pixels, size, pixel size [lateral, axial] (mm).
pub struct RealFrames {
    pub frames: Vec<Vec<u8>>,
    pub width: usize,
    pub height: usize,
    pub pixel_mm: [f64; 2],
}

/// The real PLUS frames and their pixel size from the device set's ImageToProbe (the lengths of
/// its image x and y columns).
pub fn plus_frames(dir: &Path) -> anyhow::Result<RealFrames> {
    let seq_path = dir.join("SpinePhantomFreehand.igs.mha");
    let xml_path = dir.join("PlusDeviceSet_SpinePhantomFreehandReconstructionOnly.xml");
    if !seq_path.exists() {
        bail!("{} is absent (set SONONAV_SHARED_DATA to the shared data folder)", seq_path.display());
    }
    let seq = sim_probe::io::metaimage::Sequence::read(&seq_path)?;
    let xml = std::fs::read_to_string(&xml_path).with_context(|| format!("reading {}", xml_path.display()))?;
    let m = PlusConfig::parse(&xml, "Probe").with_context(|| xml_path.display().to_string())?.image_to_probe;
    let col = |j: usize| (0..3).map(|r| m[r * 4 + j].powi(2)).sum::<f64>().sqrt();
    let frames = (0..seq.frames.len()).filter_map(|i| seq.frame_pixels(i)).collect();
    Ok(RealFrames { frames, width: seq.width(), height: seq.height(), pixel_mm: [col(0), col(1)] })
}

/// One row of the realism table.
struct Row {
    name: String,
    stats: ImageStats,
    n: usize,
}

fn fmt_row(r: &Row) -> String {
    let s = &r.stats;
    format!(
        "| {} | {} | {:.3} | {:.2} | {:.2} | {:.1} % | {:.2} | {:.1} % | {:.2} % |",
        r.name,
        r.n,
        s.speckle_contrast,
        s.acf_axial_mm,
        s.acf_lateral_mm,
        100.0 * s.shadow_mean_rel,
        s.shadow_cv,
        100.0 * s.shadow_mode_share,
        100.0 * s.zero_share
    )
}

/// Nearest-neighbour resize for the figure.
fn resize(img: &[u8], w: usize, h: usize, nw: usize, nh: usize) -> Vec<u8> {
    (0..nh).flat_map(|r| (0..nw).map(move |c| img[(r * h / nh) * w + c * w / nw])).collect()
}

/// Upright transverse and sagittal slices along a phantom's midline (the volume's own look).
fn slices(ph: &Phantom, n: usize) -> Vec<Vec<u8>> {
    let slicer = Slicer::new(&ph.volume);
    let kin = ProbeKinematics::new(ph.skin.clone());
    let params = ImagingParams::default();
    let ([x0, x1], [y0, y1]) = ph.skin.bounds();
    let x = 0.5 * (x0 + x1);
    (0..n)
        .map(|k| {
            let y = y0 + (0.25 + 0.5 * k as f64 / n as f64) * (y1 - y0);
            let yaw = if k % 2 == 0 { -std::f64::consts::FRAC_PI_2 } else { 0.0 };
            slicer.slice(&kin.upright(x + if k % 2 == 0 { 0.0 } else { 0.012 }, y, yaw), &params)
        })
        .collect()
}

pub fn realism(spec: &PhantomSpec, cache: &Path, out: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let RealFrames { frames: real, width: rw, height: rh, pixel_mm: rpx } = plus_frames(&shared_data().join("plus"))?;
    let real_stats: Vec<ImageStats> = real
        .iter()
        .map(|f| image_stats(f, rw, rh, rpx, Some(&column_mask(f, rw, rh))).map_err(anyhow::Error::msg))
        .collect::<anyhow::Result<_>>()?;
    // Simulated frames: every 20 mm along the centre line of the patient's own sweep.
    let spec2 = PhantomSpec { model: PhantomModel::V2, size: PhantomSize::Full, ..*spec };
    let body = v2::body(&spec2);
    let (dims, sp) = v2::grid(spec2.size);
    let labels = Labels::rasterise(&body, dims, sp, v2::ORIGIN_MM);
    let plan = v2::SweepPlan::for_size(spec2.size);
    let poses = v2::sweep_poses(&body, &labels, &plan);
    let centre: Vec<_> =
        poses.iter().filter(|p| (p.translation[0] - body.centre[0] - body.subject.spine_x).abs() < 1e-6).collect();
    let every = (20.0 / plan.step) as usize;
    let picked: Vec<_> = centre.iter().step_by(every).map(|p| **p).collect();
    let frames = v2::simulate_frames(&labels, &picked, &plan, body.subject.texture_seed, 2);
    let (fw, fh) = plan.frame_size();
    let mask = plan.mask();
    let sim_stats: Vec<ImageStats> =
        frames.iter().filter_map(|(_, f)| image_stats(f, fw, fh, [plan.pixel; 2], Some(&mask)).ok()).collect();
    let ph2 = Phantom::generate_cached(&spec2, cache).map_err(anyhow::Error::msg)?;
    let ph1 = Phantom::generate(&PhantomSpec { model: PhantomModel::V1, size: PhantomSize::Full, ..*spec })
        .map_err(anyhow::Error::msg)?;
    let (s2, s1) = (slices(&ph2, 10), slices(&ph1, 10));
    let stats_of = |imgs: &[Vec<u8>]| {
        imgs.iter().filter_map(|i| image_stats(i, 150, 150, [0.5; 2], None).ok()).collect::<Vec<_>>()
    };
    let (v2_stats, v1_stats) = (stats_of(&s2), stats_of(&s1));
    let rows = [
        Row { name: "real PLUS frames".into(), n: real_stats.len(), stats: median_stats(&real_stats) },
        Row { name: "v2 sweep frames".into(), n: sim_stats.len(), stats: median_stats(&sim_stats) },
        Row { name: "v2 volume slices".into(), n: v2_stats.len(), stats: median_stats(&v2_stats) },
        Row { name: "v1 volume slices".into(), n: v1_stats.len(), stats: median_stats(&v1_stats) },
    ];
    let mut md = String::new();
    writeln!(
        md,
        "Realism (median over images; `sononav phantom --realism --seed {} --subject {}`)\n",
        spec.seed, spec.subject
    )?;
    writeln!(
        md,
        "| images | n | speckle contrast | ACF½ axial mm | ACF½ lateral mm | shadow mean / tissue | shadow std/mean | shadow mode share | zeros below skin |"
    )?;
    writeln!(md, "|---|---|---|---|---|---|---|---|---|")?;
    for r in &rows {
        writeln!(md, "{}", fmt_row(r))?;
    }
    let (re, si) = (&rows[0].stats, &rows[1].stats);
    let within2 = |a: f64, b: f64| a / b <= 2.0 && b / a <= 2.0;
    let checks = [
        ("speckle contrast within ×2 of real", within2(si.speckle_contrast, re.speckle_contrast)),
        ("axial ACF half-width within ×2", within2(si.acf_axial_mm, re.acf_axial_mm)),
        ("lateral ACF half-width within ×2", within2(si.acf_lateral_mm, re.acf_lateral_mm)),
        ("shadow mean 2–25 % of tissue", (0.02..=0.25).contains(&si.shadow_mean_rel)),
        ("shadow mode share ≤ 20 %", si.shadow_mode_share <= 0.2),
        ("zeros ≤ 1 % below the skin", si.zero_share <= 0.01),
    ];
    writeln!(md, "\nSweep frames against the real frames:\n")?;
    for (what, ok) in checks {
        writeln!(md, "- {what}: {}", if ok { "yes" } else { "**no**" })?;
    }
    writeln!(md, "\nMean intensity per 5 mm below the skin:\n")?;
    for r in &rows {
        let p: Vec<String> = r.stats.depth_profile.iter().take(12).map(|v| format!("{v:.0}")).collect();
        writeln!(md, "- {}: {}", r.name, p.join(" "))?;
    }
    // The figure: real frame (its data columns), simulated frame, v2 slice, v1 slice, 240 px high.
    let f0 = &real[real.len() / 2];
    let m = column_mask(f0, rw, rh);
    let cols: Vec<usize> = (0..rw).filter(|c| m[*c]).collect();
    let (c0, c1) = (cols.first().copied().unwrap_or(0), cols.last().copied().unwrap_or(rw - 1));
    let crop: Vec<u8> = (0..rh).flat_map(|r| f0[r * rw + c0..=r * rw + c1].to_vec()).collect();
    let cw = c1 - c0 + 1;
    let hgt = 240;
    let panel = |img: &[u8], w: usize, h: usize, mm: [f64; 2]| {
        let nw = ((w as f64 * mm[0]) / (h as f64 * mm[1]) * hgt as f64).round() as usize;
        (resize(img, w, h, nw.max(1), hgt), nw.max(1))
    };
    let sim_frame = &frames[frames.len() / 2].1;
    let panels = [
        panel(&crop, cw, rh, rpx),
        panel(sim_frame, fw, fh, [plan.pixel; 2]),
        panel(&s2[0], 150, 150, [0.5; 2]),
        panel(&s1[0], 150, 150, [0.5; 2]),
    ];
    let gap = 6;
    let total = panels.iter().map(|p| p.1).sum::<usize>() + gap * (panels.len() + 1);
    let mut fig = vec![64u8; total * (hgt + 2 * gap)];
    let mut x = gap;
    for (img, w) in &panels {
        for r in 0..hgt {
            fig[(r + gap) * total + x..][..*w].copy_from_slice(&img[r * w..(r + 1) * w]);
        }
        x += w + gap;
    }
    write_gray(&out.join("realism.png"), total, hgt + 2 * gap, &fig)?;
    writeln!(
        md,
        "\nFigure `realism.png`: real PLUS frame, v2 sweep frame, v2 volume slice, v1 volume slice (same height; widths to scale)."
    )?;
    std::fs::write(out.join("realism.md"), &md)?;
    print!("{md}");
    println!("wrote {}/realism.{{md,png}}", out.display());
    Ok(())
}

pub fn look_alikes(seed: u64, cache: &Path, out: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let specs = volumes_of(PhantomModel::V2, Split::Inter, seed, PhantomSize::Full);
    let params = ImagingParams::default();
    let b = bar(specs.len(), "inter-subject volumes");
    let mut per: Vec<(PhantomSpec, Vec<v2::LookAlikes>, Vec<sim_probe::phantom::Difficulty>)> = vec![];
    for spec in &specs {
        let ph = Phantom::generate_cached(spec, cache).map_err(anyhow::Error::msg)?;
        let slicer = Slicer::new(&ph.volume);
        let la = sim_probe::phantom::look_alikes(&ph, &slicer, &params).map_err(anyhow::Error::msg)?;
        let d = sim_probe::phantom::difficulty(
            &ph,
            &slicer,
            &params,
            40,
            7 + spec.subject as u64 * 100 + spec.session as u64,
        );
        if per.is_empty() {
            look_alike_figure(&ph, &slicer, &params, &out.join("look_alikes.png"))?;
        }
        per.push((*spec, la, d));
        b.inc(1);
    }
    b.finish_and_clear();
    let mut md = String::new();
    writeln!(
        md,
        "Look-alikes over {} inter-subject v2 volumes (`sononav phantom --look-alikes --seed {seed}`): median SSIM to the reference\n",
        specs.len()
    )?;
    writeln!(md, "| view | one level up | one level down | mirror pose | near (≤ 5 mm / 5°) | far (> 20 mm / 20°) |")?;
    writeln!(md, "|---|---|---|---|---|---|")?;
    for v in StdView::ALL {
        let pick = |f: &dyn Fn(&v2::LookAlikes) -> Option<f64>| {
            let x: Vec<f64> =
                per.iter().flat_map(|(_, la, _)| la.iter().filter(|l| l.view == v).filter_map(f)).collect();
            if x.is_empty() { "–".to_string() } else { format!("{:.3}", median(&x)) }
        };
        let diff = |near: bool| {
            let x: Vec<f64> = per
                .iter()
                .flat_map(|(_, _, d)| {
                    d.iter().filter(|d| d.view == v).map(|d| if near { d.near_median() } else { d.far_median() })
                })
                .collect();
            median(&x)
        };
        writeln!(
            md,
            "| {} | {} | {} | {} | {:.3} | {:.3} |",
            v.name(),
            pick(&|l| Some(l.up)),
            pick(&|l| Some(l.down)),
            pick(&|l| l.mirror),
            diff(true),
            diff(false)
        )?;
    }
    writeln!(md, "\nPer volume (up / down / mirror):\n")?;
    for (s, la, _) in &per {
        let cells: Vec<String> = la
            .iter()
            .map(|l| {
                format!(
                    "{} {:.2}/{:.2}/{}",
                    l.view.name(),
                    l.up,
                    l.down,
                    l.mirror.map_or("–".into(), |m| format!("{m:.2}"))
                )
            })
            .collect();
        writeln!(md, "- subject {} session {}: {}", s.subject, s.session, cells.join(", "))?;
    }
    std::fs::write(out.join("look_alikes.md"), &md)?;
    print!("{md}");
    println!("wrote {}/look_alikes.{{md,png}}", out.display());
    Ok(())
}

/// One row per view: the reference, one level up, one level down, the mirror pose (the first
/// inter-subject volume), so a reader sees what the SSIMs compare.
fn look_alike_figure(ph: &Phantom, slicer: &Slicer, params: &ImagingParams, path: &Path) -> anyhow::Result<()> {
    let body = ph.body.as_deref().context("look-alikes need a v2 patient")?;
    let kin = ProbeKinematics::new(ph.skin.clone());
    let k = ph.spec.target_level;
    let (w, h, gap) = (params.width, params.height, 4);
    let (fw, fh) = (4 * w + 3 * gap, 3 * h + 2 * gap);
    let mut fig = vec![255u8; fw * fh];
    for (r, &v) in StdView::ALL.iter().enumerate() {
        let cells = [(k, 1.0), (k - 1, 1.0), (k + 1, 1.0), (k, -1.0)];
        for (c, &(level, side)) in cells.iter().enumerate() {
            if v == StdView::Tsp && c == 3 {
                continue;
            }
            let img = slicer.slice(&v2::view_pose(body, &kin, v, level, side), params);
            for y in 0..h {
                let o = (r * (h + gap) + y) * fw + c * (w + gap);
                fig[o..o + w].copy_from_slice(&img[y * w..(y + 1) * w]);
            }
        }
    }
    write_gray(path, fw, fh, &fig)?;
    Ok(())
}

/// Generates and caches every v2 benchmark volume (train, intra, inter: 41 of 17 subjects).
pub fn benchmark(seed: u64, size: PhantomSize, cache: &Path) -> anyhow::Result<()> {
    let specs: Vec<PhantomSpec> = [Split::Train, Split::Intra, Split::Inter]
        .iter()
        .flat_map(|s| volumes_of(PhantomModel::V2, *s, seed, size))
        .collect();
    let t = std::time::Instant::now();
    let b = bar(specs.len(), "v2 benchmark");
    let threads = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    for spec in &specs {
        v2::cached_volume(spec, cache, threads).map_err(anyhow::Error::msg)?;
        b.inc(1);
    }
    b.finish_and_clear();
    println!("{} v2 volumes cached in {} ({:.1} min)", specs.len(), cache.display(), t.elapsed().as_secs_f64() / 60.0);
    Ok(())
}
