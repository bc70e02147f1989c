//! `sononav`: the umbrella CLI for offline work: interfaces, phantoms, confidence maps, bags,
//! benchmarks (train, evaluate, reconstruct and launch join as they land).

mod bench;
mod phantom;

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};
use confidence_map::{Params, npy, png_gray};
use sononav_msgs::schema;
use std::path::PathBuf;

#[derive(Parser)]
#[command(name = "sononav", version, about = "Autonomous robotic spine sonography (Li et al., T-MRB 2022)")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// ROS 2 interfaces sononav speaks.
    Msgs {
        #[command(subcommand)]
        command: MsgsCommand,
    },
    /// Random-walk confidence map of a PNG image, written as a float64 .npy.
    Confidence {
        input: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 2.0)]
        alpha: f64,
        #[arg(long, default_value_t = 90.0)]
        beta: f64,
        #[arg(long, default_value_t = 0.05)]
        gamma: f64,
        /// Also write the map as an 8-bit PNG (1 = white) at this path.
        #[arg(long)]
        png: Option<PathBuf>,
    },
    /// Generate a virtual patient (lumbar-spine phantom): volume, ground-truth views, previews.
    Phantom(phantom::PhantomArgs),
    /// rosbag2 MCAP bags.
    Bag {
        #[command(subcommand)]
        command: BagCommand,
    },
    /// Benchmarks, each against a baseline run in the same command.
    Bench {
        #[command(subcommand)]
        command: BenchCommand,
    },
}

#[derive(Subcommand)]
enum BagCommand {
    /// Topics, types, counts, frequencies and duration (like `ros2 bag info`); reports damage.
    Info { path: PathBuf },
}

#[derive(Subcommand)]
enum BenchCommand {
    /// ms per exact confidence map at several sizes, one core, against MONAI on the same images.
    Confidence {
        #[arg(long, value_delimiter = ',', default_values_t = [150usize, 256, 512])]
        sizes: Vec<usize>,
        #[arg(long, default_value_t = 50)]
        reps: usize,
        /// Skip the MONAI baseline.
        #[arg(long)]
        no_monai: bool,
    },
    /// Bag write/read MB/s on 150×150 images, against a plain file of the same payloads.
    Bag {
        #[arg(long, default_value_t = 2000)]
        frames: usize,
    },
    /// 150×150 trilinear slices per second on one core, against a per-pixel implementation.
    Slice {
        #[arg(long, default_value_t = 20000)]
        slices: usize,
        /// Use the small phantom (1 mm voxels) instead of the full one.
        #[arg(long)]
        small: bool,
    },
}

#[derive(Subcommand)]
enum MsgsCommand {
    /// List every known interface type.
    List,
    /// Print the `.msg` definition of a type (e.g. sensor_msgs/msg/Image).
    Show { type_name: String },
    /// Print the rosbag2 `ros2msg` schema text of a type (definition plus dependencies).
    Schema { type_name: String },
}

fn main() -> anyhow::Result<()> {
    run(Cli::parse())
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Msgs { command } => match command {
            MsgsCommand::List => {
                for t in schema::known_types() {
                    println!("{t}");
                }
            }
            MsgsCommand::Show { type_name } => match schema::definition(&type_name) {
                Some(text) => print!("{text}"),
                None => bail!("unknown type {type_name:?}; `sononav msgs list` shows the known ones"),
            },
            MsgsCommand::Schema { type_name } => {
                let text = schema::ros2msg_schema(&type_name)
                    .with_context(|| format!("{type_name:?}; `sononav msgs list` shows the known ones"))?;
                print!("{text}");
            }
        },
        Command::Confidence { input, out, alpha, beta, gamma, png } => {
            let img = png_gray::read(&input)?;
            let params = Params { alpha, beta, gamma };
            let map = confidence_map::confidence_map(&img.data, img.height, img.width, &params)
                .with_context(|| format!("confidence map of {}", input.display()))?;
            let f = std::fs::File::create(&out).with_context(|| format!("creating {}", out.display()))?;
            npy::write_f64(std::io::BufWriter::new(f), img.height, img.width, &map)
                .with_context(|| format!("writing {}", out.display()))?;
            if let Some(p) = png {
                png_gray::write_unit(&p, img.height, img.width, &map)?;
            }
            eprintln!("{}x{} map written to {}", img.height, img.width, out.display());
        }
        Command::Phantom(args) => phantom::run(args)?,
        Command::Bag { command } => match command {
            BagCommand::Info { path } => bag_info(&path)?,
        },
        Command::Bench { command } => match command {
            BenchCommand::Confidence { sizes, reps, no_monai } => {
                if sizes.iter().any(|&n| n < 2) || reps == 0 {
                    bail!("sizes must be ≥ 2 and reps ≥ 1");
                }
                bench::confidence(&sizes, reps, Params::default(), !no_monai)?;
            }
            BenchCommand::Bag { frames } => {
                if frames == 0 {
                    bail!("frames must be ≥ 1");
                }
                bench::bag(frames)?;
            }
            BenchCommand::Slice { slices, small } => {
                if slices == 0 {
                    bail!("slices must be ≥ 1");
                }
                bench::slice(slices, small)?;
            }
        },
    }
    Ok(())
}

fn bag_info(path: &std::path::Path) -> anyhow::Result<()> {
    let file = sononav_bag::resolve_mcap(path)?;
    let r = sononav_bag::read(&file)?;
    let topics = sononav_bag::summarize(&r);
    let start = topics.iter().map(|t| t.first_ns).min().unwrap_or(0);
    let end = topics.iter().map(|t| t.last_ns).max().unwrap_or(0);
    let size = std::fs::metadata(&file).map(|m| m.len()).unwrap_or(0);
    println!("Files:             {}", file.display());
    println!("Bag size:          {:.1} KiB", size as f64 / 1024.0);
    println!("Storage id:        mcap");
    println!("Duration:          {:.3} s", end.saturating_sub(start) as f64 * 1e-9);
    println!("Start:             {:.9} s", start as f64 * 1e-9);
    println!("End:               {:.9} s", end as f64 * 1e-9);
    println!("Messages:          {}", r.messages.len());
    println!("Topic information:");
    for t in &topics {
        println!(
            "  Topic: {} | Type: {} | Count: {} | Frequency: {:.2} Hz | Serialization Format: cdr",
            t.topic,
            t.type_name,
            t.count,
            t.frequency_hz()
        );
    }
    if let Some(d) = &r.damage {
        println!("DAMAGED: {d}");
        anyhow::bail!("{} is damaged: {d} (the messages above are the intact ones)", file.display());
    }
    Ok(())
}
