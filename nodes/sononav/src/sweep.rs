//! `sononav reconstruct` and `sononav sweep`: real or simulated sweeps into volumes.
//!
//! `reconstruct SEQ.igs.mha --config PLUS.xml --out V.mha` reconstructs a PLUS tracked
//! sequence as PLUS would (its calibration and VolumeReconstruction settings);
//! `reconstruct --bag SWEEP.mcap --out V.mha` reconstructs images (`/us/image_raw`, mono8)
//! paired by stamp with `/probe/pose` (world_from_probe, m), calibrated by `--config PLUS.xml`
//! (its Image→Probe transform) or, without it, the sim_probe imaging geometry (pixel pitch
//! `--pixel-mm`, image columns along the probe's y, rows along its z). `sweep` drives a raster of upright probe poses over the patient through
//! `/probe/target_pose` (impedance_command, or sim_probe in pose mode), stops at each pose,
//! and records the settled image and its pose into a bag: sweep → reconstruct gives a new
//! virtual patient.

use anyhow::{Context, bail};
use indicatif::{ProgressBar, ProgressStyle};
use sim_probe::node::{from_msg, to_msg};
use sim_probe::phantom::PhantomSpec;
use sim_probe::reconstruct::{Mat4, PlusConfig, ReconConfig, TrackedFrame, plus_frames, reconstruct};
use sim_probe::{Pose, ProbeKinematics};
use sononav_msgs::geometry_msgs::PoseStamped;
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::std_msgs::Header;
use sononav_runtime::{RosArgs, RosNode, qos};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct ReconstructArgs {
    /// A PLUS tracked sequence (.igs.mha); or use --bag.
    input: Option<PathBuf>,
    /// The PLUS device-set XML (ImageToProbe, VolumeReconstruction); with --bag it is the
    /// probe's calibration and settings (default: sim_probe's image geometry).
    #[arg(long)]
    config: Option<PathBuf>,
    /// PLUS tool names.
    #[arg(long, default_value = "Probe")]
    probe: String,
    #[arg(long, default_value = "Reference")]
    reference: String,
    /// A bag with /us/image_raw and /probe/pose (a `sononav sweep`).
    #[arg(long, conflicts_with = "input")]
    bag: Option<PathBuf>,
    /// Bag images: pixel pitch (mm).
    #[arg(long, default_value_t = 0.5)]
    pixel_mm: f64,
    /// Bag reconstructions: output voxel size (mm) and stick hole filling length (voxels).
    #[arg(long, default_value_t = 0.5)]
    spacing: f64,
    #[arg(long, default_value_t = 3)]
    fill: usize,
    /// Output volume (.mha, .nrrd, .nii, .nii.gz …).
    #[arg(long)]
    out: PathBuf,
}

pub fn reconstruct_cmd(a: ReconstructArgs) -> anyhow::Result<()> {
    let t = Instant::now();
    let (rec, n) = if let Some(bag) = &a.bag {
        // A lab's own probe: its PLUS calibration and settings; else sim_probe's geometry.
        let plus = match &a.config {
            Some(c) => {
                let xml = std::fs::read_to_string(c).with_context(|| format!("reading {}", c.display()))?;
                Some(PlusConfig::parse(&xml, &a.probe).with_context(|| c.display().to_string())?)
            }
            None => None,
        };
        let calibration = plus.as_ref().map(|p| p.image_to_probe);
        let (frames, n) = bag_frames(bag, a.pixel_mm, calibration.as_ref())?;
        let tracked: Vec<TrackedFrame> = frames
            .iter()
            .map(|(px, w, h, m)| TrackedFrame { pixels: px, width: *w, height: *h, image_to_reference: *m })
            .collect();
        let cfg = match plus {
            Some(p) => p.recon,
            None => ReconConfig { spacing: [a.spacing; 3], stick_length: a.fill, ..Default::default() },
        };
        (reconstruct(&tracked, &cfg)?, n)
    } else {
        let Some(input) = &a.input else { bail!("give a PLUS sequence (.igs.mha) or --bag") };
        let Some(config) = &a.config else { bail!("a PLUS sequence needs --config PLUS_DEVICE_SET.xml") };
        let seq = sim_probe::io::metaimage::Sequence::read(input)?;
        let xml = std::fs::read_to_string(config).with_context(|| format!("reading {}", config.display()))?;
        let plus = PlusConfig::parse(&xml, &a.probe).with_context(|| config.display().to_string())?;
        let pixels = seq.image.volume.to_u8();
        let frames = plus_frames(&seq, &pixels, &plus.image_to_probe, &a.probe, &a.reference)?;
        let n = frames.len();
        (reconstruct(&frames, &plus.recon)?, n)
    };
    sim_probe::io::write_volume(&a.out, &rec.volume, true)?;
    let filled = rec.filled.iter().filter(|f| **f).count();
    println!(
        "reconstructed {n} frames in {:.2} s: {:?} voxels at {:?} mm, origin {:?} mm; {:.1} % filled (+{} by hole filling) → {}",
        t.elapsed().as_secs_f64(),
        rec.volume.dims,
        rec.volume.spacing,
        rec.volume.origin,
        100.0 * filled as f64 / rec.filled.len() as f64,
        rec.holes_filled,
        a.out.display()
    );
    Ok(())
}

/// ImageToProbe (mm) of sim_probe's images: column c → probe y = (c − (w−1)/2)·p, row r →
/// probe z = r·p (image z → probe x, so the matrix stays invertible).
pub fn sim_image_to_probe(width: usize, pixel_mm: f64) -> Mat4 {
    let p = pixel_mm;
    [0.0, 0.0, p, 0.0, p, 0.0, 0.0, -(width as f64 - 1.0) / 2.0 * p, 0.0, p, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
}

/// world_from_probe (m) as a 4×4 in mm.
fn probe_to_world_mm(p: &Pose) -> Mat4 {
    let r = p.rotation;
    let c = [r.apply([1.0, 0.0, 0.0]), r.apply([0.0, 1.0, 0.0]), r.apply([0.0, 0.0, 1.0])];
    let t = p.translation.map(|v| v * 1000.0);
    [
        c[0][0], c[1][0], c[2][0], t[0], c[0][1], c[1][1], c[2][1], t[1], c[0][2], c[1][2], c[2][2], t[2], 0.0, 0.0,
        0.0, 1.0,
    ]
}

type BagFrame = (Vec<u8>, usize, usize, Mat4);

/// Each mono8 `/us/image_raw` with the `/probe/pose` nearest its stamp (within 20 ms);
/// ImageToProbe is `calibration` (pixels → mm) or sim_probe's geometry.
fn bag_frames(bag: &Path, pixel_mm: f64, calibration: Option<&Mat4>) -> anyhow::Result<(Vec<BagFrame>, usize)> {
    let read = sononav_bag::read(bag)?;
    if let Some(d) = &read.damage {
        eprintln!("warning: {}: {d} (using the intact messages)", bag.display());
    }
    let mut poses: Vec<(i64, Pose)> = vec![];
    for m in read.messages.iter().filter(|m| m.topic == "/probe/pose") {
        let p: PoseStamped = m.decode()?;
        if let Ok(pose) = from_msg(&p.pose) {
            poses.push((p.header.stamp.to_nanos(), pose));
        }
    }
    poses.sort_by_key(|p| p.0);
    if poses.is_empty() {
        bail!("{} has no /probe/pose", bag.display());
    }
    let mut out = vec![];
    let mut skipped = 0;
    for m in read.messages.iter().filter(|m| m.topic == "/us/image_raw") {
        let img: Image = m.decode()?;
        if img.validate().is_err() || !matches!(img.encoding.as_str(), "mono8" | "8UC1") {
            skipped += 1;
            continue;
        }
        let s = img.header.stamp.to_nanos();
        let i = poses.partition_point(|p| p.0 < s);
        let near = [i.checked_sub(1), Some(i)]
            .into_iter()
            .flatten()
            .filter_map(|k| poses.get(k))
            .min_by_key(|p| (p.0 - s).abs());
        let Some((ps, pose)) = near.filter(|p| (p.0 - s).abs() <= 20_000_000) else {
            skipped += 1;
            continue;
        };
        let _ = ps;
        let (w, h) = (img.width as usize, img.height as usize);
        let image_to_probe = calibration.copied().unwrap_or_else(|| sim_image_to_probe(w, pixel_mm));
        let m = sim_probe::reconstruct::mat_mul(&probe_to_world_mm(pose), &image_to_probe);
        let data: Vec<u8> = (0..h).flat_map(|r| img.data[r * img.step as usize..][..w].to_vec()).collect();
        out.push((data, w, h, m));
    }
    if skipped > 0 {
        eprintln!("skipped {skipped} images (not mono8, malformed, or no pose within 20 ms)");
    }
    if out.is_empty() {
        bail!("{}: no /us/image_raw image with a pose", bag.display());
    }
    let n = out.len();
    Ok((out, n))
}

#[derive(clap::Args)]
pub struct SweepArgs {
    /// The patient (sim_probe's `volume`), for skin following; empty = the default phantom.
    #[arg(long, default_value = "")]
    volume: String,
    /// Region: x and y ranges (m) in the world frame; default: the patient's middle 60 % × 50 %.
    #[arg(long, num_args = 2, allow_hyphen_values = true)]
    x: Option<Vec<f64>>,
    #[arg(long, num_args = 2, allow_hyphen_values = true)]
    y: Option<Vec<f64>>,
    /// Distance between lanes and between frames along a lane (mm).
    #[arg(long, default_value_t = 50.0)]
    lane_mm: f64,
    #[arg(long, default_value_t = 0.5)]
    step_mm: f64,
    /// Arrival tolerance (mm) and settling time (s) before an image is taken.
    #[arg(long, default_value_t = 1.5)]
    arrive_mm: f64,
    #[arg(long, default_value_t = 0.05)]
    settle_s: f64,
    #[arg(short = 'o', long = "output")]
    out: PathBuf,
}

pub fn sweep_cmd(a: SweepArgs) -> anyhow::Result<()> {
    let p = sim_probe::patient::load(&a.volume, &PhantomSpec::default(), sim_probe::phantom::SKIN_THRESHOLD)
        .map_err(anyhow::Error::msg)?;
    let (bx, by) = p.skin.bounds();
    let kin = ProbeKinematics::new(p.skin);
    let range = |v: &Option<Vec<f64>>, b: [f64; 2], f: f64| match v {
        Some(v) => [v[0].min(v[1]), v[0].max(v[1])],
        None => {
            let (m, h) = ((b[0] + b[1]) / 2.0, (b[1] - b[0]) * f / 2.0);
            [m - h, m + h]
        }
    };
    let (x, y) = (range(&a.x, bx, 0.6), range(&a.y, by, 0.5));
    if !(a.lane_mm > 0.0 && a.step_mm > 0.0) {
        bail!("--lane-mm and --step-mm must be positive");
    }
    let poses = sim_probe::sweep::plan(&kin, x, y, a.lane_mm / 1000.0, a.step_mm / 1000.0);
    eprintln!("[sweep] {} poses: x {:.3}…{:.3} m, y {:.3}…{:.3} m", poses.len(), x[0], x[1], y[0], y[1]);
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    rt.block_on(drive(&a, &kin, &poses))
}

async fn drive(a: &SweepArgs, kin: &ProbeKinematics, plan: &[Pose]) -> anyhow::Result<()> {
    let (mut node, ()) = RosNode::start("sononav_sweep", RosArgs::from_env()?, &())?;
    let target = node.publisher::<PoseStamped>("/probe/target_pose", qos::reliable())?;
    let pose_sub = node.subscription::<PoseStamped>("/probe/pose", qos::reliable())?;
    let images = node.subscription::<Image>("/us/image_raw", qos::sensor_data())?;
    let mut shutdown = sononav_runtime::Shutdown::new()?;
    let mut bag = sononav_bag::BagWriter::create(&a.out)?;
    bag.add_topic_for::<Image>("/us/image_raw", &sononav_bag::qos_yaml(false, 5))?;
    bag.add_topic_for::<PoseStamped>("/probe/pose", &sononav_bag::qos_yaml(true, 10))?;
    // Wait for the robot side.
    let first = tokio::time::timeout(Duration::from_secs(30), pose_sub.recv())
        .await
        .context("no /probe/pose within 30 s (is impedance_command or sim_probe running?)")?;
    let start = from_msg(&first.pose).context("the first /probe/pose")?;
    let lead = sim_probe::sweep::approach(kin, &start, &plan[0]);
    let poses: Vec<(Pose, bool)> = lead.iter().map(|p| (*p, false)).chain(plan.iter().map(|p| (*p, true))).collect();
    let mut last_pose = (first.header.stamp.to_nanos(), first);
    let bar = ProgressBar::new(plan.len() as u64);
    bar.set_style(ProgressStyle::with_template("[sweep] {bar:40} {pos}/{len} poses, {eta} left").unwrap());
    let mut recorded = 0usize;
    'poses: for (goal, record) in &poses {
        target.publish(PoseStamped { header: Header::new(node.now(), "lbr_link_0"), pose: to_msg(goal) })?;
        let sent = Instant::now();
        let mut arrived: Option<i64> = None;
        loop {
            tokio::select! {
                p = pose_sub.recv() => {
                    last_pose = (p.header.stamp.to_nanos(), p);
                    if arrived.is_none()
                        && let Ok(m) = from_msg(&last_pose.1.pose)
                    {
                        let (d, t) = m.distance(goal);
                        if d * 1000.0 <= a.arrive_mm && t.to_degrees() <= 1.0 {
                            arrived = Some(last_pose.0 + (a.settle_s * 1e9) as i64);
                        }
                    }
                }
                img = images.recv() => {
                    let s = img.header.stamp.to_nanos();
                    if arrived.is_some_and(|t| s >= t) {
                        if !record {
                            continue 'poses;
                        }
                        let pose_msg = PoseStamped { header: Header { stamp: img.header.stamp, ..last_pose.1.header.clone() }, pose: last_pose.1.pose };
                        bag.write("/probe/pose", s as u64, &pose_msg)?;
                        bag.write("/us/image_raw", s as u64, &img)?;
                        recorded += 1;
                        bar.inc(1);
                        continue 'poses;
                    }
                }
                _ = shutdown.recv() => { eprintln!("[sweep] interrupted"); break 'poses; }
            }
            if sent.elapsed() > Duration::from_secs(10) {
                bar.abandon();
                bag.finish()?;
                bail!("the probe did not reach a sweep pose within 10 s (guard refusal? see /scan/status)");
            }
        }
    }
    bar.finish_and_clear();
    bag.finish()?;
    println!("recorded {recorded} images with their poses → {}", a.out.display());
    Ok(())
}
