//! `sononav bag record` and `sononav bag play`: rosbag2 MCAP files to and from live DDS,
//! untyped (payloads pass through as recorded), typed by sononav's topic table.

use crate::dds::until;
use anyhow::{Context, bail};
use futures::StreamExt;
use sononav_bag::{BagMessage, BagWriter, qos_yaml};
use sononav_runtime::qos::of_class as profile;

/// A bag written to a file.
type FileBag = BagWriter<std::io::BufWriter<std::fs::File>>;
use sononav_msgs::topics::{QosClass, lookup};
use sononav_runtime::{RawMessage, RawPublisher, RosArgs, RosNode, Shutdown};
use std::path::Path;
use std::time::{Duration, Instant, SystemTime};

/// A topic to record: its name, type and QoS class.
#[derive(Debug, Clone)]
pub struct TopicArg {
    pub name: String,
    pub type_name: String,
    pub qos: QosClass,
}

/// `/topic` (typed from the table) or `/topic:pkg/msg/Type`.
pub fn parse_topic(s: &str) -> anyhow::Result<TopicArg> {
    if let Some((name, ty)) = s.split_once(':') {
        sononav_msgs::schema::ros2msg_schema(ty).with_context(|| format!("topic {name}: type {ty}"))?;
        let qos = lookup(name).map_or(QosClass::Reliable, |t| t.qos);
        return Ok(TopicArg { name: name.into(), type_name: ty.into(), qos });
    }
    match lookup(s) {
        Some(t) => Ok(TopicArg { name: t.name.into(), type_name: t.type_name.into(), qos: t.qos }),
        None => {
            bail!("topic {s} is not one of sononav's (`sononav bag record --help`); give its type as {s}:pkg/msg/Type")
        }
    }
}

fn now_ns() -> u64 {
    SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
}

/// Records until SIGINT/SIGTERM, `duration` or `max_messages`; the file is finished (indexed)
/// on every way out.
pub async fn record(
    out: &Path,
    topics: &[TopicArg],
    duration: Option<f64>,
    max_messages: Option<usize>,
) -> anyhow::Result<()> {
    if out.extension().is_none_or(|e| e != "mcap") {
        bail!("-o {}: give a file name ending in .mcap", out.display());
    }
    if topics.is_empty() {
        bail!("name the topics to record, or --all");
    }
    let shutdown = Shutdown::new()?;
    let (mut node, _) = RosNode::start("sononav_bag_record", RosArgs::from_env()?, &())?;
    let mut writer = BagWriter::create(out)?;
    let mut subs = vec![];
    for t in topics {
        let schema = sononav_msgs::schema::ros2msg_schema(&t.type_name)?;
        let offered = match t.qos {
            QosClass::SensorData => qos_yaml(false, 5),
            QosClass::Reliable => qos_yaml(true, 10),
            QosClass::Latched => sononav_bag::qos_yaml_latched(),
        };
        writer.add_topic(&t.name, &t.type_name, &schema, &offered)?;
        subs.push(node.raw_subscription(&t.name, &t.type_name, profile(t.qos))?);
    }
    eprintln!("recording {} topic(s) to {} (Ctrl-C stops)", topics.len(), out.display());
    let mut streams = futures::stream::select_all(
        subs.iter().enumerate().map(|(i, s)| s.stream().map(move |m| (i, m)).boxed_local()),
    );
    let deadline = duration.map(|d| tokio::time::Instant::now() + Duration::from_secs_f64(d));
    let mut count = 0usize;
    let mut shutdown = shutdown;
    let result: anyhow::Result<()> = async {
        loop {
            let timeout = until(deadline);
            tokio::select! {
                Some((i, sample)) = streams.next() => {
                    let log = now_ns();
                    writer.write_raw(&topics[i].name, log, sample.source_time_ns.unwrap_or(log), &sample.message.payload)?;
                    count += 1;
                    if max_messages.is_some_and(|m| count >= m) {
                        return Ok(());
                    }
                }
                _ = shutdown.recv() => return Ok(()),
                _ = timeout => return Ok(()),
            }
        }
    }
    .await;
    drop(streams);
    writer.finish()?;
    eprintln!("recorded {count} message(s) to {}", out.display());
    result
}

/// Options of `bag play`.
pub struct PlayOptions {
    pub rate: f64,
    pub repeat: bool,
    pub topics: Vec<String>,
    pub remaps: Vec<(String, String)>,
    pub start_offset_s: f64,
    pub delay_s: f64,
}

/// Republishes a bag with its original timing (scaled by `rate`); payloads, and so header
/// stamps, are sent unchanged.
pub async fn play(path: &Path, o: &PlayOptions) -> anyhow::Result<()> {
    if !(o.rate > 0.0 && o.rate.is_finite()) {
        bail!("--rate {} must be positive", o.rate);
    }
    if o.start_offset_s.is_nan() || o.start_offset_s < 0.0 {
        bail!("--start-offset {} must be ≥ 0", o.start_offset_s);
    }
    let bag = sononav_bag::read(path)?;
    if let Some(d) = &bag.damage {
        eprintln!("warning: {}: {d}; playing the {} intact messages before it", path.display(), bag.messages.len());
    }
    let first = bag.messages.iter().map(|m| m.log_time_ns).min().unwrap_or(0);
    let start = first + (o.start_offset_s * 1e9) as u64;
    let msgs: Vec<_> = bag
        .messages
        .iter()
        .filter(|m| o.topics.is_empty() || o.topics.contains(&m.topic))
        .filter(|m| m.log_time_ns >= start)
        .collect();
    if msgs.is_empty() {
        bail!("nothing to play in {} (topics {:?}, start offset {} s)", path.display(), o.topics, o.start_offset_s);
    }
    let shutdown = Shutdown::new()?;
    let (mut node, _) = RosNode::start("sononav_bag_play", RosArgs::from_env()?, &())?;
    let mut pubs: std::collections::BTreeMap<String, (RawPublisher, QosClass)> = Default::default();
    for m in &msgs {
        if pubs.contains_key(&m.topic) {
            continue;
        }
        let target = o.remaps.iter().find(|(f, _)| *f == m.topic).map_or(m.topic.as_str(), |(_, t)| t.as_str());
        let class = lookup(&m.topic).map_or(QosClass::Reliable, |t| t.qos);
        pubs.insert(m.topic.clone(), (node.raw_publisher(target, &m.type_name, profile(class))?, class));
    }
    // Give discovery a moment so that subscribers already running get the first messages.
    tokio::time::sleep(Duration::from_secs_f64(o.delay_s.max(0.0))).await;
    let mut shutdown = shutdown;
    let mut sent = 0usize;
    loop {
        let played = paced(&msgs, start, o.rate, &mut shutdown, |m| {
            let (p, _) = &pubs[&m.topic];
            if let Err(e) = p.publish(RawMessage { payload: m.data.clone() }) {
                eprintln!("warning: {e}");
            }
        })
        .await;
        sent += played;
        if played < msgs.len() || !o.repeat {
            break;
        }
    }
    // Let reliable writers deliver what is queued before the process ends.
    for (p, class) in pubs.values() {
        if *class != QosClass::SensorData {
            p.wait_for_acknowledgments(Duration::from_secs(2));
        }
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    eprintln!("played {sent} message(s) from {}", path.display());
    Ok(())
}

/// Hands each of `msgs` to `send` at its log time after `start`, scaled by `rate`; returns how
/// many went (fewer than all when SIGINT / SIGTERM came first).
pub async fn paced(
    msgs: &[&BagMessage],
    start: u64,
    rate: f64,
    shutdown: &mut Shutdown,
    mut send: impl FnMut(&BagMessage),
) -> usize {
    let t0 = Instant::now();
    for (i, m) in msgs.iter().enumerate() {
        let due = t0 + Duration::from_secs_f64(m.log_time_ns.saturating_sub(start) as f64 / 1e9 / rate);
        tokio::select! {
            _ = tokio::time::sleep_until(due.into()) => {}
            _ = shutdown.recv() => return i,
        }
        send(m);
    }
    msgs.len()
}

/// Offline replay through the confidence-map core: every intact image of `topic` becomes a
/// `/us/confidence` map and `/us/confidence_roi` means with the image's stamp and log time.
/// Deterministic; damage in the input is reported after the intact part is processed.
pub fn replay_confidence(
    path: &Path,
    out: &Path,
    topic: Option<&str>,
    params: confidence_map::Params,
) -> anyhow::Result<()> {
    use confidence_map::node::ConfidenceNode;
    use sononav_msgs::sensor_msgs::Image;
    use sononav_msgs::sononav_msgs::RoiConfidence;
    let mut core = ConfidenceNode::new(params)?;
    let topics = |w: &mut FileBag| -> anyhow::Result<()> {
        w.add_topic_for::<Image>("/us/confidence", &qos_yaml(false, 5))?;
        w.add_topic_for::<RoiConfidence>("/us/confidence_roi", &qos_yaml(false, 5))?;
        Ok(())
    };
    replay_images(path, out, topic, topics, |img, w, t| match core.process(img) {
        Ok(o) => {
            w.write("/us/confidence", t, &o.confidence)?;
            w.write("/us/confidence_roi", t, &o.roi)?;
            Ok(None)
        }
        Err(e) => Ok(Some(e.to_string())),
    })
}

/// Offline `/view/recognition` of a bag's images through the view-recognizer core.
pub fn replay_recognizer(path: &Path, out: &Path, topic: Option<&str>, weights: Option<&Path>) -> anyhow::Result<()> {
    use sononav_msgs::sononav_msgs::ViewRecognition;
    use view_recognizer::node::Recognizer;
    let stem = weights
        .map(Path::to_path_buf)
        .unwrap_or_else(|| view_recognizer::train::shipped(view_recognizer::train::DEFAULT_WEIGHTS));
    // One thread and the CPU: the same numbers on every machine.
    tch::set_num_threads(1);
    let net = view_recognizer::model::Net::load(&stem, tch::Device::Cpu).map_err(anyhow::Error::msg)?;
    let mut core = Recognizer::new(net, 150);
    let topics = |w: &mut FileBag| -> anyhow::Result<()> {
        w.add_topic_for::<ViewRecognition>("/view/recognition", &qos_yaml(true, 10))?;
        Ok(())
    };
    replay_images(path, out, topic, topics, |img, w, t| match core.process(img) {
        Ok(r) => {
            w.write("/view/recognition", t, &r)?;
            Ok(None)
        }
        Err(e) => Ok(Some(e.to_string())),
    })
}

/// Runs every image of a bag's image topic through `f` (which writes its outputs and returns
/// a drop reason or None) into a new bag; damage is reported after the intact part.
fn replay_images(
    path: &Path,
    out: &Path,
    topic: Option<&str>,
    add_topics: impl FnOnce(&mut FileBag) -> anyhow::Result<()>,
    mut f: impl FnMut(&sononav_msgs::sensor_msgs::Image, &mut FileBag, u64) -> anyhow::Result<Option<String>>,
) -> anyhow::Result<()> {
    use sononav_msgs::sensor_msgs::Image;
    let bag = sononav_bag::read(path)?;
    let has = |t: &str| bag.messages.iter().any(|m| m.topic == t);
    let input = match topic {
        Some(t) => t.to_string(),
        None if has("/us/image") => "/us/image".into(),
        None if has("/us/image_raw") => "/us/image_raw".into(),
        None => bail!("{} has neither /us/image nor /us/image_raw; choose one with --topic", path.display()),
    };
    let mut w = BagWriter::create(out)?;
    add_topics(&mut w)?;
    let (mut done, mut dropped) = (0usize, 0usize);
    for m in bag.messages.iter().filter(|m| m.topic == input) {
        let img: Image = match m.decode() {
            Ok(i) => i,
            Err(e) => {
                eprintln!("warning: message at {} ns on {input} does not decode: {e}", m.log_time_ns);
                dropped += 1;
                continue;
            }
        };
        match f(&img, &mut w, m.log_time_ns)? {
            None => done += 1,
            Some(e) => {
                eprintln!("warning: image at {} ns dropped: {e}", m.log_time_ns);
                dropped += 1;
            }
        }
    }
    w.finish()?;
    eprintln!("{done} image(s) of {input} → {} ({dropped} dropped)", out.display());
    if let Some(d) = bag.damage {
        bail!("{}: {d} (the {done} intact image(s) before it were processed and written)", path.display());
    }
    Ok(())
}
