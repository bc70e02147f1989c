//! `sononav foxglove`: a live view for the Foxglove app (or any client of the Foxglove WebSocket
//! protocol) without a ROS 2 install. As foxglove_bridge does, every live DDS topic is advertised
//! with its `ros2msg` schema and `cdr` encoding, and each message goes out as the CDR bytes that
//! arrived (encapsulation header included), stamped with its arrival time (ns since the epoch).
//! A topic is read from DDS only while a client subscribes to it, so an idle viewer costs the
//! graph nothing.
//! With `--bag`, a rosbag2 MCAP file is played through the same server at its recorded pace,
//! each message stamped with its recorded log time.

use crate::bagcmd;
use anyhow::{Context as _, bail};
use foxglove::{Context, PartialMetadata, RawChannel, Schema, WebSocketServerHandle};
use futures::StreamExt;
use sononav_msgs::topics::{QosClass, lookup};
use sononav_runtime::qos::of_class as profile;
use sononav_runtime::{RawSubscription, RosArgs, RosNode, Shutdown};
use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

#[derive(clap::Args)]
pub struct FoxgloveArgs {
    /// Address to listen on; only this machine by default (give 0.0.0.0 to serve the network).
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    /// Port (Foxglove's default; 0 picks a free one, printed on start).
    #[arg(long, default_value_t = 8765)]
    port: u16,
    /// Play this rosbag2 MCAP file through the server instead of bridging live DDS.
    #[arg(long)]
    bag: Option<PathBuf>,
    /// With --bag: playback speed (2 = twice as fast).
    #[arg(long, default_value_t = 1.0)]
    rate: f64,
    /// With --bag: play it again and again until Ctrl-C.
    #[arg(long = "loop")]
    repeat: bool,
    /// Only these topics (default: all).
    #[arg(long, num_args = 1..)]
    topics: Vec<String>,
}

pub fn run(a: FoxgloveArgs) -> anyhow::Result<()> {
    if !(a.rate > 0.0 && a.rate.is_finite()) {
        bail!("--rate {} must be positive", a.rate);
    }
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    rt.block_on(async {
        let shutdown = Shutdown::new()?;
        let ctx = Context::new();
        let wake = Arc::new(tokio::sync::Notify::new());
        let server = ctx
            .websocket_server()
            .name("sononav")
            .listener(Arc::new(Wake(wake.clone())))
            .bind(a.host.clone(), a.port)
            .start()
            .await
            .with_context(|| format!("cannot serve on {}:{}", a.host, a.port))?;
        // Tests and scripts read the port from this line.
        eprintln!("foxglove: serving ws://{}:{} (protocol foxglove.sdk.v1)", a.host, server.port());
        let result = match &a.bag {
            Some(path) => play_bag(&ctx, path, &a, shutdown).await,
            None => bridge_live(&ctx, &a.topics, &wake, shutdown).await,
        };
        stop(server).await;
        result
    })
}

async fn stop(server: WebSocketServerHandle) {
    let _ = tokio::time::timeout(Duration::from_secs(2), server.stop().wait()).await;
}

fn channel(ctx: &Arc<Context>, topic: &str, type_name: &str, schema: &str) -> anyhow::Result<Arc<RawChannel>> {
    let schema = Schema::new(type_name, "ros2msg", schema.as_bytes().to_vec());
    ctx.channel_builder(topic)
        .message_encoding("cdr")
        .schema(schema)
        .build_raw()
        .with_context(|| format!("cannot advertise {topic}"))
}

/// One live topic on the server: its type, its channel, and while a client subscribes to it,
/// the task that feeds it from DDS.
struct Bridged {
    type_name: String,
    channel: Arc<RawChannel>,
    task: Option<tokio::task::JoinHandle<()>>,
}

/// Forwards every sample of `sub` to `channel` until the task is aborted.
fn forward(sub: RawSubscription, channel: Arc<RawChannel>) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        let mut samples = std::pin::pin!(sub.stream());
        while let Some(s) = samples.next().await {
            channel.log_with_meta(&s.message.payload, PartialMetadata::with_log_time(std::time::SystemTime::now()));
        }
    })
}

/// What changes on the server when the graph's topics are `live`: topics to add, and bridged
/// topics to withdraw (gone from the graph, or now of another type).
fn plan(
    live: &[(String, String)],
    bridged: &BTreeMap<String, String>,
    only: &[String],
) -> (Vec<(String, String)>, Vec<String>) {
    let wanted: BTreeMap<&str, &str> = live
        .iter()
        .filter(|(t, _)| only.is_empty() || only.contains(t))
        .map(|(t, ty)| (t.as_str(), ty.as_str()))
        .collect();
    let add = wanted
        .iter()
        .filter(|(t, ty)| bridged.get(**t).is_none_or(|b| b != **ty))
        .map(|(t, ty)| (t.to_string(), ty.to_string()))
        .collect();
    let withdraw =
        bridged.iter().filter(|(t, ty)| wanted.get(t.as_str()) != Some(&ty.as_str())).map(|(t, _)| t.clone()).collect();
    (add, withdraw)
}

/// The QoS to read a topic with: the table's for sononav's topics; otherwise best effort,
/// which matches reliable and best-effort writers alike.
fn qos_for(topic: &str) -> QosClass {
    lookup(topic).map_or(QosClass::SensorData, |t| t.qos)
}

/// Wakes the bridge when a client subscribes or unsubscribes.
struct Wake(Arc<tokio::sync::Notify>);

impl foxglove::websocket::ServerListener for Wake {
    fn on_subscribe(&self, _: foxglove::websocket::Client, _: foxglove::websocket::ChannelView) {
        self.0.notify_one();
    }
    fn on_unsubscribe(&self, _: foxglove::websocket::Client, _: foxglove::websocket::ChannelView) {
        self.0.notify_one();
    }
}

/// Bridges the live graph until SIGINT / SIGTERM: advertises topics as they come and go, and
/// reads a topic from DDS only while a client subscribes to it (as foxglove_bridge does).
async fn bridge_live(
    ctx: &Arc<Context>,
    only: &[String],
    wake: &tokio::sync::Notify,
    mut shutdown: Shutdown,
) -> anyhow::Result<()> {
    let (mut node, _) = RosNode::start("sononav_foxglove", RosArgs::from_env()?, &())?;
    let mut bridged: BTreeMap<String, Bridged> = BTreeMap::new();
    let mut unknown: BTreeSet<String> = BTreeSet::new();
    let mut tick = tokio::time::interval(Duration::from_millis(500));
    loop {
        tokio::select! {
            _ = tick.tick() => {}
            _ = wake.notified() => {}
            _ = shutdown.recv() => break,
        }
        let types: BTreeMap<String, String> = bridged.iter().map(|(t, b)| (t.clone(), b.type_name.clone())).collect();
        let (add, withdraw) = plan(&node.discovered_topics(), &types, only);
        for topic in withdraw {
            if let Some(b) = bridged.remove(&topic) {
                if let Some(t) = b.task {
                    t.abort();
                }
                b.channel.close();
                eprintln!("foxglove: withdrew {topic}");
            }
        }
        for (topic, type_name) in add {
            let Ok(schema) = sononav_msgs::schema::ros2msg_schema(&type_name) else {
                if unknown.insert(format!("{topic} {type_name}")) {
                    eprintln!("foxglove: skipping {topic}: no definition of {type_name} (`sononav msgs list`)");
                }
                continue;
            };
            let channel = channel(ctx, &topic, &type_name, &schema)?;
            eprintln!("foxglove: advertised {topic} ({type_name})");
            bridged.insert(topic, Bridged { type_name, channel, task: None });
        }
        for (topic, b) in &mut bridged {
            match (&b.task, b.channel.has_sinks()) {
                // One topic that cannot be read must not end the view of the others: say so, and
                // try again on the next pass.
                (None, true) => match node.raw_subscription(topic, &b.type_name, profile(qos_for(topic))) {
                    Ok(sub) => b.task = Some(forward(sub, b.channel.clone())),
                    Err(e) => eprintln!("foxglove: cannot read {topic}: {e}"),
                },
                (Some(t), false) => {
                    t.abort();
                    b.task = None;
                }
                _ => {}
            }
        }
    }
    for t in bridged.into_values().filter_map(|b| b.task) {
        t.abort();
    }
    Ok(())
}

/// Plays a bag through the server once a client has subscribed to one of its topics.
async fn play_bag(
    ctx: &Arc<Context>,
    path: &std::path::Path,
    a: &FoxgloveArgs,
    mut shutdown: Shutdown,
) -> anyhow::Result<()> {
    let bag = sononav_bag::read(path)?;
    if let Some(d) = &bag.damage {
        eprintln!("warning: {}: {d}; playing the {} intact messages before it", path.display(), bag.messages.len());
    }
    let msgs: Vec<_> = bag.messages.iter().filter(|m| a.topics.is_empty() || a.topics.contains(&m.topic)).collect();
    if msgs.is_empty() {
        bail!("nothing to play in {} (topics {:?})", path.display(), a.topics);
    }
    let mut channels: BTreeMap<&str, Arc<RawChannel>> = BTreeMap::new();
    for m in &msgs {
        if channels.contains_key(m.topic.as_str()) {
            continue;
        }
        // The bag's own schema text first: it is what the recorder knew the type as.
        let schema = match bag.schemas.get(&m.type_name) {
            Some(s) => s.clone(),
            None => sononav_msgs::schema::ros2msg_schema(&m.type_name)
                .with_context(|| format!("{}: {} has no schema in the bag", m.topic, m.type_name))?,
        };
        channels.insert(&m.topic, channel(ctx, &m.topic, &m.type_name, &schema)?);
        eprintln!("foxglove: advertised {} ({})", m.topic, m.type_name);
    }
    eprintln!("foxglove: waiting for a client to subscribe (Ctrl-C stops)");
    loop {
        tokio::select! {
            _ = tokio::time::sleep(Duration::from_millis(50)) => {}
            _ = shutdown.recv() => return Ok(()),
        }
        if channels.values().any(|c| c.has_sinks()) {
            break;
        }
    }
    // A client subscribes to its topics one message after another: give it a moment.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let start = msgs.iter().map(|m| m.log_time_ns).min().unwrap_or(0);
    let mut sent = 0usize;
    loop {
        let played = bagcmd::paced(&msgs, start, a.rate, &mut shutdown, |m| {
            channels[m.topic.as_str()].log_with_meta(&m.data, PartialMetadata::with_log_time(m.log_time_ns));
        })
        .await;
        sent += played;
        if played < msgs.len() || !a.repeat {
            break;
        }
    }
    // The server's queue drains before it stops.
    tokio::time::sleep(Duration::from_millis(300)).await;
    eprintln!("foxglove: played {sent} message(s) from {}", path.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn live(v: &[(&str, &str)]) -> Vec<(String, String)> {
        v.iter().map(|(a, b)| (a.to_string(), b.to_string())).collect()
    }

    #[test]
    fn new_topics_are_added_and_gone_or_retyped_ones_withdrawn() {
        let bridged: BTreeMap<String, String> =
            [("/a", "std_msgs/msg/String"), ("/b", "sensor_msgs/msg/Image")].map(|(a, b)| (a.into(), b.into())).into();
        let (add, gone) =
            plan(&live(&[("/a", "std_msgs/msg/String"), ("/c", "geometry_msgs/msg/PoseStamped")]), &bridged, &[]);
        assert_eq!(add, live(&[("/c", "geometry_msgs/msg/PoseStamped")]));
        assert_eq!(gone, vec!["/b".to_string()]);
        // A topic whose type changed is withdrawn and advertised again with the new one.
        let (add, gone) = plan(&live(&[("/a", "std_msgs/msg/Header")]), &bridged, &[]);
        assert_eq!(add, live(&[("/a", "std_msgs/msg/Header")]));
        assert_eq!(gone, vec!["/a".to_string(), "/b".to_string()]);
    }

    #[test]
    fn only_the_named_topics_are_bridged() {
        let (add, gone) = plan(
            &live(&[("/a", "std_msgs/msg/String"), ("/c", "std_msgs/msg/String")]),
            &BTreeMap::new(),
            &["/c".into()],
        );
        assert_eq!(add, live(&[("/c", "std_msgs/msg/String")]));
        assert!(gone.is_empty());
    }

    #[test]
    fn unknown_topics_are_read_best_effort_and_the_tables_with_their_qos() {
        assert_eq!(qos_for("/somebody/else"), QosClass::SensorData);
        assert_eq!(qos_for("/scan/status"), lookup("/scan/status").unwrap().qos);
    }
}
