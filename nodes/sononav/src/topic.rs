//! `sononav topic list | echo | hz | pub` over DDS, for machines without a ROS 2 install:
//! payloads are decoded with sononav's own message types.

use crate::dds::until;
use anyhow::{Context, bail};
use futures::StreamExt;
use sononav_msgs::topics::{QosClass, lookup};
use sononav_runtime::qos::of_class as profile;
use sononav_runtime::{RawMessage, RosArgs, RosNode, Shutdown};
use std::time::{Duration, Instant};

/// Calls `$f::<T>()` for the message type named `$name` (`pkg/msg/Type`).
macro_rules! with_type {
    ($name:expr, $f:ident $(, $arg:expr)*) => {{
        use ::sononav_msgs::{builtin_interfaces, geometry_msgs, lbr_fri_idl, sensor_msgs, std_msgs};
        use ::sononav_msgs::sononav_msgs as nav;
        match $name {
            "builtin_interfaces/msg/Time" => $f::<builtin_interfaces::Time>($($arg),*),
            "builtin_interfaces/msg/Duration" => $f::<builtin_interfaces::Duration>($($arg),*),
            "rosgraph_msgs/msg/Clock" => $f::<builtin_interfaces::Clock>($($arg),*),
            "std_msgs/msg/Header" => $f::<std_msgs::Header>($($arg),*),
            "std_msgs/msg/String" => $f::<std_msgs::StringMsg>($($arg),*),
            "geometry_msgs/msg/Point" => $f::<geometry_msgs::Point>($($arg),*),
            "geometry_msgs/msg/Vector3" => $f::<geometry_msgs::Vector3>($($arg),*),
            "geometry_msgs/msg/Quaternion" => $f::<geometry_msgs::Quaternion>($($arg),*),
            "geometry_msgs/msg/Pose" => $f::<geometry_msgs::Pose>($($arg),*),
            "geometry_msgs/msg/PoseStamped" => $f::<geometry_msgs::PoseStamped>($($arg),*),
            "geometry_msgs/msg/Wrench" => $f::<geometry_msgs::Wrench>($($arg),*),
            "geometry_msgs/msg/WrenchStamped" => $f::<geometry_msgs::WrenchStamped>($($arg),*),
            "geometry_msgs/msg/Twist" => $f::<geometry_msgs::Twist>($($arg),*),
            "geometry_msgs/msg/TwistStamped" => $f::<geometry_msgs::TwistStamped>($($arg),*),
            "sensor_msgs/msg/Image" => $f::<sensor_msgs::Image>($($arg),*),
            "sensor_msgs/msg/JointState" => $f::<sensor_msgs::JointState>($($arg),*),
            "lbr_fri_idl/msg/LBRState" => $f::<lbr_fri_idl::LBRState>($($arg),*),
            "lbr_fri_idl/msg/LBRWrenchCommand" => $f::<lbr_fri_idl::LBRWrenchCommand>($($arg),*),
            "lbr_fri_idl/msg/LBRJointPositionCommand" => $f::<lbr_fri_idl::LBRJointPositionCommand>($($arg),*),
            "sononav_msgs/msg/NavigationQ" => $f::<nav::NavigationQ>($($arg),*),
            "sononav_msgs/msg/ViewRecognition" => $f::<nav::ViewRecognition>($($arg),*),
            "sononav_msgs/msg/ScanStatus" => $f::<nav::ScanStatus>($($arg),*),
            "sononav_msgs/msg/RoiConfidence" => $f::<nav::RoiConfidence>($($arg),*),
            other => bail!("unknown message type {other:?}; `sononav msgs list` shows the known ones"),
        }
    }};
}

fn to_yaml_t<T: sononav_msgs::RosMessage>(cdr: &[u8], full: bool) -> anyhow::Result<String> {
    let msg: T = sononav_msgs::decode(cdr).with_context(|| format!("decoding a {}", T::type_name()))?;
    let mut v = serde_yaml::to_value(&msg)?;
    if !full {
        shorten(&mut v);
    }
    Ok(serde_yaml::to_string(&v)?)
}

/// Long arrays (image data) become a count, as `ros2 topic echo --no-arr` does.
fn shorten(v: &mut serde_yaml::Value) {
    match v {
        serde_yaml::Value::Sequence(s) if s.len() > 32 => {
            *v = serde_yaml::Value::String(format!("<{} values>", s.len()))
        }
        serde_yaml::Value::Sequence(s) => s.iter_mut().for_each(shorten),
        serde_yaml::Value::Mapping(m) => m.iter_mut().for_each(|(_, x)| shorten(x)),
        _ => {}
    }
}

fn from_yaml_t<T: sononav_msgs::RosMessage>(yaml: &str) -> anyhow::Result<Vec<u8>> {
    let msg: T = serde_yaml::from_str(yaml).with_context(|| format!("{yaml:?} is not a {}", T::type_name()))?;
    Ok(sononav_msgs::encode(&msg)?)
}

pub fn to_yaml(type_name: &str, cdr: &[u8], full: bool) -> anyhow::Result<String> {
    with_type!(type_name, to_yaml_t, cdr, full)
}

pub fn from_yaml(type_name: &str, yaml: &str) -> anyhow::Result<Vec<u8>> {
    with_type!(type_name, from_yaml_t, yaml)
}

fn start(name: &str) -> anyhow::Result<RosNode> {
    Ok(RosNode::start(name, RosArgs::from_env()?, &())?.0)
}

/// The type of a topic: sononav's table, else what discovery has seen within `wait`.
async fn type_of(node: &RosNode, topic: &str, wait: Duration) -> anyhow::Result<(String, QosClass)> {
    if let Some(t) = lookup(topic) {
        return Ok((t.type_name.to_string(), t.qos));
    }
    let t0 = Instant::now();
    loop {
        if let Some((_, ty)) = node.discovered_topics().into_iter().find(|(n, _)| n == topic) {
            return Ok((ty, QosClass::SensorData));
        }
        if t0.elapsed() > wait {
            bail!("unknown topic {topic}: not one of sononav's and not seen on DDS within {} s", wait.as_secs_f64());
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

pub async fn list(wait_s: f64) -> anyhow::Result<()> {
    let node = start("sononav_topic_list")?;
    tokio::time::sleep(Duration::from_secs_f64(wait_s)).await;
    let mut topics = node.discovered_topics();
    topics.sort();
    topics.dedup();
    for (name, ty) in topics {
        println!("{name} [{ty}]");
    }
    Ok(())
}

pub async fn echo(topic: &str, count: Option<usize>, full: bool) -> anyhow::Result<()> {
    let mut node = start("sononav_topic_echo")?;
    let (ty, class) = type_of(&node, topic, Duration::from_secs(3)).await?;
    // Check the type is decodable before waiting for data.
    if with_type!(ty.as_str(), check_t).is_err() {
        bail!("topic {topic} has type {ty}, which sononav cannot decode");
    }
    let sub = node.raw_subscription(topic, &ty, profile(class))?;
    let mut shutdown = Shutdown::new()?;
    let mut stream = Box::pin(sub.stream());
    let mut n = 0;
    loop {
        tokio::select! {
            Some(s) = stream.next() => {
                match to_yaml(&ty, &s.message.payload, full) {
                    Ok(y) => println!("{y}---"),
                    Err(e) => eprintln!("warning: {e:#}"),
                }
                n += 1;
                if count.is_some_and(|c| n >= c) {
                    return Ok(());
                }
            }
            _ = shutdown.recv() => return Ok(()),
        }
    }
}

/// The type's ROS name (to check that sononav knows the type).
fn check_t<T: sononav_msgs::RosMessage>() -> anyhow::Result<String> {
    Ok(T::type_name())
}

pub async fn hz(topic: &str, duration: Option<f64>) -> anyhow::Result<()> {
    let mut node = start("sononav_topic_hz")?;
    let (ty, class) = type_of(&node, topic, Duration::from_secs(3)).await?;
    let sub = node.raw_subscription(topic, &ty, profile(class))?;
    let mut shutdown = Shutdown::new()?;
    let mut stream = Box::pin(sub.stream());
    let mut times: Vec<Instant> = vec![];
    let mut report = tokio::time::interval(Duration::from_secs(1));
    let end = duration.map(|d| tokio::time::Instant::now() + Duration::from_secs_f64(d));
    let print = |times: &[Instant]| {
        if times.len() >= 2 {
            let span = times.last().unwrap().duration_since(times[0]).as_secs_f64();
            println!("average rate: {:.3} Hz over {} messages", (times.len() - 1) as f64 / span, times.len());
        } else {
            println!("no messages yet on {topic}");
        }
    };
    loop {
        let stop = until(end);
        tokio::select! {
            Some(_) = stream.next() => times.push(Instant::now()),
            _ = report.tick() => print(&times),
            _ = stop => { print(&times); return Ok(()); }
            _ = shutdown.recv() => return Ok(()),
        }
    }
}

pub async fn publish(topic: &str, ty: &str, yaml: &str, rate: f64, count: usize) -> anyhow::Result<()> {
    let payload = from_yaml(ty, yaml)?;
    let class = lookup(topic).map_or(QosClass::Reliable, |t| t.qos);
    let mut node = start("sononav_topic_pub")?;
    let p = node.raw_publisher(topic, ty, profile(class))?;
    // Let discovery match subscribers first.
    tokio::time::sleep(Duration::from_secs(1)).await;
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / rate));
    for _ in 0..count {
        tick.tick().await;
        p.publish(RawMessage { payload: payload.clone() })?;
    }
    if class != QosClass::SensorData {
        p.wait_for_acknowledgments(Duration::from_secs(2));
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    eprintln!("published {count} {ty} on {topic}");
    Ok(())
}
