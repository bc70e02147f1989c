//! A sononav node seen from a plain ROS 2 peer: its parameters through the standard
//! rcl_interfaces services (what `ros2 param list/get` call), its tracing logs on `/rosout`,
//! and sim time from `/clock`.

use ros2_client::rcl_interfaces::{
    GetParametersRequest, GetParametersResponse, ListParametersRequest, ListParametersResponse,
};
use ros2_client::{Name, NodeName, NodeOptions, ServiceMapping, ServiceTypeName};
use serde::{Deserialize, Serialize};
use sononav_msgs::builtin_interfaces::{Clock, Time};
use sononav_runtime::{DiscoveryConfig, RosArgs, RosNode, qos};
use std::time::Duration;

const DOMAIN: u16 = 63;

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Config {
    gain: f64,
    mode: String,
    limits: Limits,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Limits {
    tilt_deg: f64,
}

fn peer() -> ros2_client::Node {
    let cfg = DiscoveryConfig { domain_id: DOMAIN, localhost_only: true };
    let ctx = sononav_runtime::node::create_context(&cfg).unwrap();
    let mut node =
        ctx.new_node(NodeName::new("/", "test_peer").unwrap(), NodeOptions::new().enable_rosout(false)).unwrap();
    let spinner = node.spinner().unwrap();
    std::thread::spawn(move || futures::executor::block_on(spinner.spin()));
    node
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn parameters_rosout_and_sim_time_over_dds() {
    let args = RosArgs::parse(["--ros-args", "-r", "__node:=param_probe", "-p", "gain:=3", "-p", "use_sim_time:=true"])
        .unwrap();
    let defaults = Config { gain: 1.0, mode: "pose".into(), limits: Limits { tilt_deg: 30.0 } };
    let (node, cfg) = RosNode::start_in(
        &DiscoveryConfig { domain_id: DOMAIN, localhost_only: true },
        "unused_default_name",
        args,
        &defaults,
    )
    .unwrap();
    assert_eq!(cfg.gain, 3.0);
    assert_eq!(node.fully_qualified_name(), "/param_probe");

    let mut peer = peer();
    let sqos = qos::reliable();

    // ros2 param list
    let list = peer
        .create_client::<ListParametersRequest, ListParametersResponse>(
            ServiceMapping::Enhanced,
            &Name::new("/param_probe", "list_parameters").unwrap(),
            &ServiceTypeName::new("rcl_interfaces", "ListParameters"),
            sqos.clone(),
            sqos.clone(),
        )
        .unwrap();
    let names = tokio::time::timeout(Duration::from_secs(30), async {
        // See get_parameters below: wait and ask with short timeouts, again until answered.
        loop {
            let _ = tokio::time::timeout(Duration::from_secs(3), list.wait_for_service(&peer)).await;
            let id = list.async_send_request(ListParametersRequest { prefixes: vec![], depth: 0 }).await.unwrap();
            if let Ok(r) = tokio::time::timeout(Duration::from_secs(3), list.async_receive_response(id)).await {
                break r.unwrap().result.names;
            }
        }
    })
    .await
    .expect("list_parameters answered");
    for n in ["gain", "mode", "limits.tilt_deg", "use_sim_time"] {
        assert!(names.iter().any(|x| x == n), "{n} missing from {names:?}");
    }

    // ros2 param get
    let get = peer
        .create_client::<GetParametersRequest, GetParametersResponse>(
            ServiceMapping::Enhanced,
            &Name::new("/param_probe", "get_parameters").unwrap(),
            &ServiceTypeName::new("rcl_interfaces", "GetParameters"),
            sqos.clone(),
            sqos.clone(),
        )
        .unwrap();
    let values = tokio::time::timeout(Duration::from_secs(30), async {
        // ros2-client can miss a match reported before the wait, and a request sent before the
        // match is lost: wait and ask with short timeouts, again until answered.
        loop {
            let _ = tokio::time::timeout(Duration::from_secs(3), get.wait_for_service(&peer)).await;
            let req = GetParametersRequest { names: vec!["gain".into(), "limits.tilt_deg".into(), "mode".into()] };
            let id = get.async_send_request(req).await.unwrap();
            if let Ok(r) = tokio::time::timeout(Duration::from_secs(3), get.async_receive_response(id)).await {
                break r.unwrap().values;
            }
        }
    })
    .await
    .expect("get_parameters answered");
    assert_eq!(values[0].double_value, 3.0);
    assert_eq!(values[1].double_value, 30.0);
    assert_eq!(values[2].string_value, "pose");

    // /rosout carries tracing events.
    let rosout_topic = peer
        .create_topic(
            &Name::new("/", "rosout").unwrap(),
            ros2_client::MessageTypeName::new("rcl_interfaces", "Log"),
            &qos::reliable(),
        )
        .unwrap();
    let rosout = peer.create_subscription::<ros2_client::Log>(&rosout_topic, Some(qos::reliable_depth(100))).unwrap();
    let got = tokio::time::timeout(Duration::from_secs(30), async {
        loop {
            tracing::info!("hello from sononav");
            tokio::time::sleep(Duration::from_millis(100)).await;
            while let Ok(Some((log, _))) = rosout.take() {
                if log.msg.contains("hello from sononav") {
                    return log;
                }
            }
        }
    })
    .await
    .expect("tracing event on /rosout");
    assert_eq!(got.name, "param_probe");
    assert_eq!(got.level, 20);

    // Sim time: /clock drives node.now() when use_sim_time is true.
    let clock_topic = peer
        .create_topic(
            &Name::new("/", "clock").unwrap(),
            ros2_client::MessageTypeName::new("rosgraph_msgs", "Clock"),
            &qos::reliable(),
        )
        .unwrap();
    let clock_pub = peer.create_publisher::<Clock>(&clock_topic, None).unwrap();
    let t = Time { sec: 1234, nanosec: 5678 };
    tokio::time::timeout(Duration::from_secs(30), async {
        loop {
            clock_pub.publish(Clock { clock: t }).unwrap();
            tokio::time::sleep(Duration::from_millis(100)).await;
            if node.now() == t {
                break;
            }
        }
    })
    .await
    .expect("node.now() follows /clock");
}
