//! `sononav phantom`: writes a virtual patient (volume, views.yaml, previews) or, with
//! `--compare`, a figure of phantom slices beside slices of another volume.

use anyhow::{Context, bail};
use sim_probe::phantom::{Phantom, PhantomModel, PhantomSize, PhantomSpec};
use sim_probe::preview::{tile, write_gray};
use sim_probe::{ImagingParams, Mat3, Pose, Slicer, StdView};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct PhantomArgs {
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long, default_value_t = 0)]
    subject: u32,
    #[arg(long, default_value_t = 0)]
    session: u32,
    /// full (350×400×275 at 0.5 mm) or small (1 mm, for tests).
    #[arg(long, default_value = "full")]
    size: String,
    /// Target interspace: 1 = L1–L2 … 4 = L4–L5.
    #[arg(long, default_value_t = 3)]
    target_level: u8,
    /// Output folder (created). With --compare: where the figure goes (default: the temp dir).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Instead of writing a phantom, write a side-by-side figure of its views and slices of this volume.
    #[arg(long)]
    compare: Option<PathBuf>,
    /// Which virtual patient: v2 (a morphometric spine scanned by a simulated robotic sweep,
    /// the one the shipped models use) or v1 (the first, geometric phantom).
    #[arg(long, default_value = "v2")]
    model: String,
    /// Write the realism report to --out (real PLUS frames beside v2 sweep frames and slices of
    /// the v2 and v1 volumes of this seed / subject).
    #[arg(long)]
    realism: bool,
    /// Write the look-alike report over the 8 inter-subject v2 volumes of --seed to --out.
    #[arg(long)]
    look_alikes: bool,
    /// Generate and cache all 41 v2 benchmark volumes of --seed and --size.
    #[arg(long)]
    benchmark: bool,
    /// Where v2 volumes are cached (made on first use, reused by spec).
    #[arg(long, default_value = "data/cache")]
    cache: PathBuf,
}

pub fn run(a: PhantomArgs) -> anyhow::Result<()> {
    let size = match a.size.as_str() {
        "full" => PhantomSize::Full,
        "small" => PhantomSize::Small,
        other => bail!("--size {other:?}: expected full or small"),
    };
    let model = a.model.parse::<PhantomModel>().map_err(anyhow::Error::msg)?;
    let spec =
        PhantomSpec { seed: a.seed, subject: a.subject, session: a.session, size, target_level: a.target_level, model };
    let report_dir = || a.out.clone().unwrap_or_else(|| PathBuf::from("docs/results/phantom_v2"));
    if a.realism {
        return crate::v2report::realism(&spec, &a.cache, &report_dir());
    }
    if a.look_alikes {
        return crate::v2report::look_alikes(a.seed, &a.cache, &report_dir());
    }
    if a.benchmark {
        return crate::v2report::benchmark(a.seed, size, &a.cache);
    }
    let t = std::time::Instant::now();
    let ph = Phantom::generate(&spec).map_err(anyhow::Error::msg)?;
    eprintln!("phantom {:?} generated in {:.1} s", ph.volume.dims, t.elapsed().as_secs_f64());
    let params = ImagingParams::default();
    let slicer = Slicer::new(&ph.volume);
    if let Some(other) = a.compare {
        let out = a.out.unwrap_or_else(|| std::env::temp_dir().join("sononav-phantom-compare"));
        return compare(&ph, &slicer, &params, &other, &out);
    }
    let Some(out) = a.out else { bail!("--out DIR is required") };
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let vol_name = "phantom.mha";
    sim_probe::io::write_volume(&out.join(vol_name), &ph.volume, true)?;
    let views = ph.views_file(vol_name, &params);
    let yaml = serde_yaml::to_string(&views)?;
    let header = "# sononav phantom: world_from_probe of each standard view (position m, quaternion x y z w),\n\
                  # frame lbr_link_0; the volume's geometry is in mm.\n";
    std::fs::write(out.join("views.yaml"), format!("{header}{yaml}"))?;
    let refs = ph.reference_images(&slicer, &params);
    for (v, img) in &refs {
        write_gray(&out.join(format!("{}.png", v.name())), params.width, params.height, img)?;
    }
    let imgs: Vec<&[u8]> = refs.iter().map(|(_, i)| i.as_slice()).collect();
    let (w, h, t) = tile(&imgs, params.width, params.height, 3);
    write_gray(&out.join("views.png"), w, h, &t)?;
    println!("wrote {}/{{phantom.mha, views.yaml, PSL.png, PSAP.png, TSP.png, views.png}}", out.display());
    Ok(())
}

/// Three planes through the volume's centre, probe at its top looking down: sagittal (array
/// along y), transverse (array along x) and oblique (45°).
fn centre_slices(vol: &sim_probe::Volume, slicer: &Slicer, params: &ImagingParams) -> Vec<Vec<u8>> {
    let c = vol.world_from_index([0, 1, 2].map(|a| (vol.dims[a] as f64 - 1.0) / 2.0));
    // The highest corner: the probe starts above all the data.
    let top = (0..8)
        .map(|k: usize| {
            let corner = [0, 1, 2].map(|a| if k >> a & 1 == 0 { 0.0 } else { vol.dims[a] as f64 - 1.0 });
            vol.world_from_index(corner)[2]
        })
        .fold(f64::NEG_INFINITY, f64::max);
    [0.0f64, -90.0, 45.0]
        .iter()
        .map(|yaw| {
            let (s, co) = yaw.to_radians().sin_cos();
            let y = [-s, co, 0.0];
            let z = [0.0, 0.0, -1.0];
            let r = Mat3::from_columns(sim_probe::geom::cross(y, z), y, z);
            slicer.slice(&Pose::new(r, [c[0] / 1000.0, c[1] / 1000.0, top / 1000.0]), params)
        })
        .collect()
}

fn compare(ph: &Phantom, slicer: &Slicer, params: &ImagingParams, other: &Path, out: &Path) -> anyhow::Result<()> {
    let vol = sim_probe::io::read_volume(other)?;
    eprintln!("{}: {:?} voxels at {:?} mm", other.display(), vol.dims, vol.spacing);
    let theirs = Slicer::new(&vol);
    let real = centre_slices(&vol, &theirs, params);
    let mine = centre_slices(&ph.volume, slicer, params);
    let views: Vec<Vec<u8>> = StdView::ALL.iter().map(|v| slicer.slice(&ph.view(*v), params)).collect();
    // Row 1: phantom standard views; row 2: phantom centre planes; row 3: the other volume's.
    let all: Vec<&[u8]> = views.iter().chain(&mine).chain(&real).map(|v| v.as_slice()).collect();
    let (w, h, t) = tile(&all, params.width, params.height, 3);
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let path = out.join("phantom_vs_volume.png");
    write_gray(&path, w, h, &t)?;
    println!(
        "wrote {} (rows: phantom PSL/PSAP/TSP; phantom sagittal/transverse/oblique through its centre; the same planes through {})",
        path.display(),
        other.display()
    );
    Ok(())
}
