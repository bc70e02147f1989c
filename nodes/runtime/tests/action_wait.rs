//! `GoalClient::wait_for_server` must find a server whose discovery events it missed.
//!
//! ros2-client tells a waiting client about matches through a per-waiter channel of 8 events,
//! filled with `try_send`: when more than 8 graph events arrive before the waiter runs again
//! (a graph of nodes starting at once, on a loaded machine), the rest are dropped. The match
//! itself is still recorded in the node's map, but the waiter re-reads that map only on an event,
//! so a dropped match left `sononav bench latency` waiting 60 s for a server that had been up
//! for 58 (BENCHMARKS.md). Here the waiter is polled once and starved while 12 publishers (events
//! it does not re-read on) and then the server appear, and must still complete.
//!
//! Loopback only, ROS_DOMAIN_ID 80 (tests/README.md).

use sononav_msgs::sononav_msgs::{AcquireViewFeedback, AcquireViewGoal, AcquireViewResult, ScanStatus};
use sononav_runtime::{DiscoveryConfig, RosArgs, RosNode, qos};
use std::time::{Duration, Instant};

const DOMAIN: u16 = 80;
const FLOOD: usize = 12;
const ACTION: &str = "/wait_test/acquire_view";
const TYPE: &str = "sononav_msgs/action/AcquireView";

#[tokio::test(flavor = "current_thread")]
async fn a_server_whose_match_events_were_dropped_is_still_found() {
    let disc = DiscoveryConfig { domain_id: DOMAIN, localhost_only: true };
    let (mut me, ()) = RosNode::start_in(&disc, "wait_client", RosArgs::default(), &()).unwrap();
    let client = me.action_client::<AcquireViewGoal, AcquireViewResult, AcquireViewFeedback>(ACTION, TYPE).unwrap();
    let subs: Vec<_> = (0..FLOOD)
        .map(|i| me.subscription::<ScanStatus>(&format!("/wait_test/flood{i}"), qos::reliable()).unwrap())
        .collect();

    // The flood node first, fully discovered: its built-in readers (parameter services,
    // rosout, ros_discovery_info) match ours before the wait starts listening.
    let (mut flood, ()) = RosNode::start_in(&disc, "wait_flood", RosArgs::default(), &()).unwrap();
    tokio::time::sleep(Duration::from_secs(2)).await;

    // Poll the wait once (it registers its event channels and finds nothing), then hold it
    // without polling, as a busy machine would.
    let mut wait = Box::pin(client.wait_for_server(&mut me));
    assert!(futures::poll!(wait.as_mut()).is_pending(), "no server yet, so the wait cannot be done");

    // More publisher matches than the channel holds: it fills with events that are not the
    // subscription match the wait re-reads its map on.
    let pubs: Vec<_> = (0..FLOOD)
        .map(|i| flood.publisher::<ScanStatus>(&format!("/wait_test/flood{i}"), qos::reliable()).unwrap())
        .collect();
    let t = Instant::now();
    while pubs.iter().any(|p| p.subscription_count(&flood) == 0) {
        assert!(t.elapsed() < Duration::from_secs(30), "the flood's publishers never matched");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
    // The server: its match events find the channel full.
    let (mut server_node, ()) = RosNode::start_in(&disc, "wait_server", RosArgs::default(), &()).unwrap();
    let _server =
        server_node.action_server::<AcquireViewGoal, AcquireViewResult, AcquireViewFeedback>(ACTION, TYPE).unwrap();
    // Loopback discovery takes well under a second; give it three.
    tokio::time::sleep(Duration::from_secs(3)).await;

    let t = Instant::now();
    let found = tokio::time::timeout(Duration::from_secs(10), wait).await;
    assert!(found.is_ok(), "the server is up, but the wait did not see it within 10 s");
    eprintln!("found the server {:.2} s after the wait was resumed", t.elapsed().as_secs_f64());
    drop(subs);
}
