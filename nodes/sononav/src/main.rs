//! `sononav`: the umbrella CLI for offline work: interfaces, phantoms, confidence maps, bags,
//! benchmarks (train, evaluate, reconstruct and launch join as they land).

mod acquire;
mod bagcmd;
mod bench;
mod dds;
mod foxglove;
mod latency;
mod launch;
mod phantom;
mod plot;
mod policy;
mod recognizer;
mod sweep;
mod topic;
mod v2report;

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
        #[command(flatten)]
        params: MapParams,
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
    /// Live topics over DDS, without a ROS 2 install (sononav's message types).
    Topic {
        #[command(subcommand)]
        command: TopicCommand,
    },
    /// A running node's parameters over DDS (what `ros2 param get|set` do), without a ROS 2 install.
    Param {
        #[command(subcommand)]
        command: ParamCommand,
    },
    /// Train the view recognizer on the benchmark volumes (DESIGN.md §7).
    TrainRecognizer(recognizer::TrainArgs),
    /// Precision, recall, F1 and the confusion matrix of a recognizer on a test set.
    EvaluateRecognizer(recognizer::EvalArgs),
    /// Train a navigation policy (DQN, SonoQNet) for one view (DESIGN.md §5).
    TrainPolicy(policy::TrainArgs),
    /// The Table III protocol on the intra- or inter-subject test volumes.
    Evaluate(policy::EvalArgs),
    /// Rank training snapshots of a policy on the validation split; copy the best.
    SelectPolicy(policy::SelectArgs),
    /// Tracked frames → a volume: a PLUS sequence with its device-set XML, or a sweep bag.
    Reconstruct(sweep::ReconstructArgs),
    /// A raster sweep over the patient through /probe/target_pose, recorded to a bag.
    Sweep(sweep::SweepArgs),
    /// Acquire standard views through the coordinator's /scan/acquire_view action; table and figures.
    Acquire(acquire::AcquireArgs),
    /// Start a node graph described in a YAML file (see launch_scripts/); Ctrl-C stops it.
    Launch { file: PathBuf },
    /// The ROI-selection study of the acoustic-shadow reward (DESIGN.md §5): ρ per ROI and view.
    RoiAnalysis(policy::RoiArgs),
    /// A live view for the Foxglove app: every DDS topic (or a bag's) over a WebSocket on 127.0.0.1:8765.
    Foxglove(foxglove::FoxgloveArgs),
    /// Benchmarks, each against a baseline run in the same command.
    Bench {
        #[command(subcommand)]
        command: BenchCommand,
    },
}

#[derive(Subcommand)]
enum ParamCommand {
    /// Print a parameter's value, e.g. `sononav param get /impedance_command contact_force_n`.
    Get { node: String, name: String },
    /// Set a parameter (the value as on a `-p` command line); the node applies it or says why not.
    Set { node: String, name: String, value: String },
}

#[derive(Subcommand)]
enum BagCommand {
    /// Topics, types, counts, frequencies and duration (like `ros2 bag info`); reports damage.
    Info { path: PathBuf },
    /// Records topics from DDS into a rosbag2 MCAP file until Ctrl-C (or --duration).
    ///
    /// Topics are sononav's (DESIGN.md §2: /us/image_raw, /us/image, /us/confidence,
    /// /us/confidence_roi, /nav/q_values, /view/recognition, /probe/pose, /probe/target_pose,
    /// /scan/status, /lbr/command/wrench, /lbr/state) or any `/topic:pkg/msg/Type`.
    Record {
        #[arg(short = 'o', long = "output")]
        out: PathBuf,
        topics: Vec<String>,
        /// Every sononav topic.
        #[arg(long)]
        all: bool,
        /// Stop after this many seconds.
        #[arg(long)]
        duration: Option<f64>,
        /// Stop after this many messages.
        #[arg(long)]
        max_messages: Option<usize>,
    },
    /// Republishes a bag on DDS with its original timing; payloads (and header stamps) unchanged.
    Play {
        path: PathBuf,
        #[arg(long, default_value_t = 1.0)]
        rate: f64,
        /// Start again at the end.
        #[arg(long = "loop")]
        repeat: bool,
        /// Only these topics.
        #[arg(long, num_args = 1..)]
        topics: Vec<String>,
        /// Publish topic FROM as TO (`FROM:=TO`), repeatable.
        #[arg(long)]
        remap: Vec<String>,
        /// Skip the first S seconds.
        #[arg(long, default_value_t = 0.0)]
        start_offset: f64,
        /// Seconds to wait for discovery before the first message.
        #[arg(long, default_value_t = 1.0)]
        delay: f64,
    },
    /// Feeds a bag's images through a core without DDS, writing a bag of the outputs.
    Replay {
        path: PathBuf,
        /// The core: `confidence` (the confidence map and its ROI means) or `recognizer`
        /// (`/view/recognition` from the view recognizer).
        #[arg(long, default_value = "confidence")]
        through: String,
        /// Recognizer weights (model stem); default: the shipped v2_cpu_nomsf.
        #[arg(long)]
        weights: Option<PathBuf>,
        #[arg(short = 'o', long = "output")]
        out: PathBuf,
        /// Input topic (default: /us/image, else /us/image_raw).
        #[arg(long)]
        topic: Option<String>,
        #[command(flatten)]
        params: MapParams,
    },
}

/// The confidence map's α, β, γ (DESIGN.md §6).
#[derive(clap::Args)]
struct MapParams {
    #[arg(long, default_value_t = 2.0)]
    alpha: f64,
    #[arg(long, default_value_t = 90.0)]
    beta: f64,
    #[arg(long, default_value_t = 0.05)]
    gamma: f64,
}

impl MapParams {
    fn params(&self) -> Params {
        Params { alpha: self.alpha, beta: self.beta, gamma: self.gamma }
    }
}

#[derive(Subcommand)]
enum TopicCommand {
    /// Topics seen by DDS discovery, with their types.
    List {
        /// Seconds to listen for discovery.
        #[arg(long, default_value_t = 2.0)]
        wait: f64,
    },
    /// Prints each message as YAML (long arrays as a count unless --full).
    Echo {
        topic: String,
        /// Stop after this many messages.
        #[arg(long)]
        count: Option<usize>,
        #[arg(long)]
        full: bool,
    },
    /// The message rate, every second.
    Hz {
        topic: String,
        /// Stop after this many seconds (and print the rate over all of them).
        #[arg(long)]
        duration: Option<f64>,
    },
    /// Publishes a message given as YAML, e.g. `pub /probe/target_pose geometry_msgs/msg/PoseStamped '{...}'`.
    Pub {
        topic: String,
        type_name: String,
        yaml: String,
        #[arg(long, default_value_t = 1.0)]
        rate: f64,
        #[arg(long, default_value_t = 1)]
        count: usize,
    },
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
    /// Navigation-environment steps/s including the confidence map, against no map.
    Env {
        #[arg(long, default_value_t = 500)]
        steps: usize,
    },
    /// SonoQNet forward latency (batch 1, CPU): the frozen paper net against its training form, and the cpu net.
    Policy {
        #[arg(long, default_value_t = 100)]
        reps: usize,
        #[arg(long, default_value_t = 1)]
        threads: i32,
    },
    /// View-recognizer latency per image (MSF + forward), against VGG-16 on the same images.
    Recognizer {
        /// Model stem; default: the shipped v2_cpu_nomsf.
        #[arg(long)]
        weights: Option<PathBuf>,
        #[arg(long, default_value_t = 200)]
        reps: usize,
        #[arg(long, default_value_t = 1)]
        threads: i32,
    },
    /// Bag write/read MB/s on 150×150 images, against a plain file of the same payloads.
    Bag {
        #[arg(long, default_value_t = 2000)]
        frames: usize,
    },
    /// Image → command latency of the scan graph over loopback DDS at 30 Hz (p50/p99), against
    /// the same work in one process. Starts the nodes built next to this binary.
    Latency {
        /// Decisions to measure.
        #[arg(long, default_value_t = 60)]
        steps: u32,
        /// ROS_DOMAIN_ID of the graph (loopback only).
        #[arg(long, default_value_t = 75)]
        domain: u16,
        /// The view acquired while measuring (psl, psap, tsp).
        #[arg(long, default_value = "psap")]
        view: String,
    },
    /// Volume reconstruction frames/s on PLUS's spine sequence, against a per-pixel reference.
    Reconstruct {
        #[arg(long, default_value_t = 3)]
        reps: usize,
    },
    /// One v2 virtual patient (anatomy, sweep, reconstruction) on one thread, phase by phase.
    Phantom {
        /// The small patient (1 mm voxels) instead of the full one.
        #[arg(long)]
        small: bool,
    },
    /// 150×150 trilinear slices per second on one core, against a per-pixel implementation.
    Slice {
        #[arg(long, default_value_t = 20000)]
        slices: usize,
        /// Use the small phantom (1 mm voxels) instead of the full one.
        #[arg(long)]
        small: bool,
        /// Which virtual patient to slice: v2 or v1 (cached in data/cache).
        #[arg(long, default_value = "v2")]
        model: String,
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

async fn param(command: ParamCommand) -> anyhow::Result<()> {
    let (mut me, ()) = sononav_runtime::RosNode::start("sononav_param", sononav_runtime::RosArgs::from_env()?, &())?;
    let wait = std::time::Duration::from_secs(10);
    let absolute = |n: &str| if n.starts_with('/') { n.to_string() } else { format!("/{n}") };
    match command {
        ParamCommand::Get { node, name } => {
            let v = me.parameter_of(&absolute(&node), &name, wait).await?;
            println!("{}", serde_yaml::to_string(&v.to_yaml())?.trim_end());
        }
        ParamCommand::Set { node, name, value } => {
            let v = sononav_runtime::ParamValue::parse_cli(&value)?;
            match me.set_parameter_of(&absolute(&node), &name, &v, wait).await? {
                Ok(()) => println!("Set parameter successful"),
                Err(reason) => bail!("setting parameter failed: {reason}"),
            }
        }
    }
    Ok(())
}

fn main() -> anyhow::Result<()> {
    run(Cli::parse())
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_current_thread().enable_all().build()?)
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Msgs { command } => msgs(command)?,
        Command::Confidence { input, out, params, png } => confidence(&input, &out, params.params(), png.as_deref())?,
        Command::Phantom(args) => phantom::run(args)?,
        Command::TrainRecognizer(a) => recognizer::train_cmd(a)?,
        Command::TrainPolicy(a) => policy::train(a)?,
        Command::Evaluate(a) => policy::evaluate(a)?,
        Command::SelectPolicy(a) => policy::select(a)?,
        Command::RoiAnalysis(a) => policy::roi_analysis(a)?,
        Command::Acquire(a) => acquire::run(a)?,
        Command::Reconstruct(a) => sweep::reconstruct_cmd(a)?,
        Command::Sweep(a) => sweep::sweep_cmd(a)?,
        Command::Launch { file } => launch_until_signal(&file)?,
        Command::EvaluateRecognizer(a) => recognizer::evaluate_cmd(a)?,
        Command::Param { command } => runtime()?.block_on(param(command))?,
        Command::Topic { command } => topic_cmd(command)?,
        Command::Bag { command } => bag(command)?,
        Command::Bench { command } => bench_cmd(command)?,
        Command::Foxglove(a) => foxglove::run(a)?,
    }
    Ok(())
}

fn msgs(command: MsgsCommand) -> anyhow::Result<()> {
    match command {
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
    }
    Ok(())
}

fn confidence(
    input: &std::path::Path,
    out: &std::path::Path,
    params: Params,
    png: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    let img = png_gray::read(input)?;
    let map = confidence_map::confidence_map(&img.data, img.height, img.width, &params)
        .with_context(|| format!("confidence map of {}", input.display()))?;
    let f = std::fs::File::create(out).with_context(|| format!("creating {}", out.display()))?;
    npy::write_f64(std::io::BufWriter::new(f), img.height, img.width, &map)
        .with_context(|| format!("writing {}", out.display()))?;
    if let Some(p) = png {
        png_gray::write_unit(p, img.height, img.width, &map)?;
    }
    eprintln!("{}x{} map written to {}", img.height, img.width, out.display());
    Ok(())
}

/// Runs a launch file until SIGINT / SIGTERM (installed before any node starts, so an early
/// Ctrl-C is not lost).
fn launch_until_signal(file: &std::path::Path) -> anyhow::Result<()> {
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = stop.clone();
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    // Installed before any node starts, so an early Ctrl-C is not lost.
    let mut int = rt.block_on(async { tokio::signal::unix::signal(tokio::signal::unix::SignalKind::interrupt()) })?;
    let mut term = rt.block_on(async { tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) })?;
    std::thread::spawn(move || {
        rt.block_on(async {
            tokio::select! {
                _ = int.recv() => {}
                _ = term.recv() => {}
            }
        });
        flag.store(true, std::sync::atomic::Ordering::SeqCst);
    });
    launch::run(file, stop)
}

fn topic_cmd(command: TopicCommand) -> anyhow::Result<()> {
    let rt = runtime()?;
    match command {
        TopicCommand::List { wait } => rt.block_on(topic::list(wait))?,
        TopicCommand::Echo { topic, count, full } => rt.block_on(topic::echo(&topic, count, full))?,
        TopicCommand::Hz { topic, duration } => rt.block_on(topic::hz(&topic, duration))?,
        TopicCommand::Pub { topic, type_name, yaml, rate, count } => {
            if !(rate > 0.0 && rate.is_finite()) || count == 0 {
                bail!("--rate must be positive and --count ≥ 1");
            }
            rt.block_on(topic::publish(&topic, &type_name, &yaml, rate, count))?
        }
    }
    Ok(())
}

fn bag(command: BagCommand) -> anyhow::Result<()> {
    match command {
        BagCommand::Info { path } => bag_info(&path)?,
        BagCommand::Record { out, topics, all, duration, max_messages } => {
            let specs: Vec<bagcmd::TopicArg> = if all {
                sononav_msgs::topics::SONONAV_TOPICS
                    .iter()
                    .map(|t| bagcmd::TopicArg { name: t.name.into(), type_name: t.type_name.into(), qos: t.qos })
                    .collect()
            } else {
                topics.iter().map(|t| bagcmd::parse_topic(t)).collect::<anyhow::Result<_>>()?
            };
            runtime()?.block_on(bagcmd::record(&out, &specs, duration, max_messages))?;
        }
        BagCommand::Play { path, rate, repeat, topics, remap, start_offset, delay } => {
            let remaps = remap
                .iter()
                .map(|r| r.split_once(":=").map(|(a, b)| (a.to_string(), b.to_string())))
                .collect::<Option<Vec<_>>>()
                .with_context(|| format!("--remap {remap:?}: expected FROM:=TO"))?;
            let o = bagcmd::PlayOptions { rate, repeat, topics, remaps, start_offset_s: start_offset, delay_s: delay };
            runtime()?.block_on(bagcmd::play(&path, &o))?;
        }
        BagCommand::Replay { path, through, out, topic, params, weights } => match through.as_str() {
            "confidence" => bagcmd::replay_confidence(&path, &out, topic.as_deref(), params.params())?,
            "recognizer" => bagcmd::replay_recognizer(&path, &out, topic.as_deref(), weights.as_deref())?,
            other => bail!("--through {other:?}: confidence or recognizer (the policy joins with the coordinator)"),
        },
    }
    Ok(())
}

fn bench_cmd(command: BenchCommand) -> anyhow::Result<()> {
    match command {
        BenchCommand::Confidence { sizes, reps, no_monai } => {
            if sizes.iter().any(|&n| n < 2) || reps == 0 {
                bail!("sizes must be ≥ 2 and reps ≥ 1");
            }
            bench::confidence(&sizes, reps, Params::default(), !no_monai)?;
        }
        BenchCommand::Env { steps } => {
            if steps == 0 {
                bail!("steps must be ≥ 1");
            }
            policy::bench_env(steps)?;
        }
        BenchCommand::Policy { reps, threads } => {
            if reps == 0 || threads < 1 {
                bail!("reps and threads must be ≥ 1");
            }
            policy::bench_policy(reps, threads)?;
        }
        BenchCommand::Recognizer { weights, reps, threads } => {
            if reps == 0 || threads < 1 {
                bail!("reps and threads must be ≥ 1");
            }
            recognizer::bench(weights, reps, threads)?;
        }
        BenchCommand::Bag { frames } => {
            if frames == 0 {
                bail!("frames must be ≥ 1");
            }
            bench::bag(frames)?;
        }
        BenchCommand::Reconstruct { reps } => bench::reconstruct(reps)?,
        BenchCommand::Phantom { small } => bench::phantom(small)?,
        BenchCommand::Latency { steps, domain, view } => {
            if steps == 0 {
                bail!("steps must be ≥ 1");
            }
            let v: scan_model::StdView = view.parse()?;
            latency::run(steps, domain, v.index() as u8)?
        }
        BenchCommand::Slice { slices, small, model } => {
            if slices == 0 {
                bail!("slices must be ≥ 1");
            }
            let model = model.parse::<sim_probe::PhantomModel>().map_err(anyhow::Error::msg)?;
            bench::slice(slices, small, model)?;
        }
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
