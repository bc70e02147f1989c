//! impedance_command + sim_probe in robot mode over loopback DDS: the measured probe pose
//! converges to each target within 1 mm / 1°; the tf2 chain equals /probe/pose at its stamp; when the robot's state stops, the command
//! node holds and says so on /scan/status within the timeout.

use sim_probe::node::{from_msg, to_msg};
use sim_probe::phantom::{Phantom, PhantomSize, PhantomSpec};
use sim_probe::{Mat3, Pose, ProbeKinematics, StdView};
use sononav_integration_tests::{loopback_env, robot_sim_args, workspace_bin};
use sononav_msgs::geometry_msgs::PoseStamped;
use sononav_msgs::sononav_msgs::ScanStatus;
use sononav_msgs::std_msgs::Header;
use sononav_msgs::tf2_msgs::TFMessage;
use sononav_runtime::{DiscoveryConfig, RosArgs, RosNode, qos};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const DOMAIN: u16 = 69;

fn spawn(bin: &str, args: &[String]) -> Child {
    Command::new(workspace_bin(bin)).envs(loopback_env(DOMAIN)).args(args).stderr(Stdio::piped()).spawn().unwrap()
}

fn stop(c: Child) -> String {
    let _ = Command::new("kill").args(["-INT", &c.id().to_string()]).status();
    let out = c.wait_with_output().unwrap();
    String::from_utf8_lossy(&out.stderr).to_string()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn measured_pose_converges_to_each_target_and_stale_state_holds() {
    let ph = Phantom::generate(&PhantomSpec { size: PhantomSize::Small, ..Default::default() }).unwrap();
    let dir = std::env::temp_dir().join(format!("robot_command_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let vol = dir.join("patient.mha");
    sim_probe::io::write_volume(&vol, &ph.volume, true).unwrap();
    let psl = ph.view(StdView::Psl);
    let q = psl.quat();
    let t = psl.translation;
    let sim = spawn("sim_probe", &robot_sim_args(&vol, t, [q.x, q.y, q.z, q.w]));
    let cmd = spawn(
        "impedance_command",
        &[
            "--ros-args".into(),
            "-p".into(),
            "rate_hz:=250.0".into(),
            "-p".into(),
            "cartesian_target_topic:=/lbr/command/pose".into(),
        ],
    );

    let disc = DiscoveryConfig { domain_id: DOMAIN, localhost_only: true };
    let (mut me, _) = RosNode::start_in(&disc, "robot_check", RosArgs::default(), &()).unwrap();
    let poses = me.subscription::<PoseStamped>("/probe/pose", qos::reliable()).unwrap();
    let status = me.subscription::<ScanStatus>("/scan/status", qos::reliable()).unwrap();
    let target_pub = me.publisher::<PoseStamped>("/probe/target_pose", qos::reliable()).unwrap();
    let cartesian = me.subscription::<PoseStamped>("/lbr/command/pose", qos::reliable()).unwrap();
    let description =
        me.subscription::<sononav_msgs::std_msgs::StringMsg>("/robot_description", qos::latched()).unwrap();
    let joint_states =
        me.subscription::<sononav_msgs::sensor_msgs::JointState>("/joint_states", qos::reliable()).unwrap();
    let tf = me.subscription::<TFMessage>("/tf", qos::reliable_depth(400)).unwrap();
    let tf_static = me.subscription::<TFMessage>("/tf_static", qos::latched()).unwrap();

    let kin = ProbeKinematics::new(ph.skin.clone());
    let shifted = kin.on_skin(&Pose::new(psl.rotation, [t[0], t[1] + 0.010, 0.0]));
    let turned = kin.on_skin(&Pose::new(
        Mat3::from_axis_angle([0.0, 0.0, 1.0], 5f64.to_radians()).mul(&shifted.rotation),
        shifted.translation,
    ));
    let targets = [shifted, turned, ph.view(StdView::Psap), psl];

    let result = tokio::time::timeout(Duration::from_secs(90), async {
        // The command node publishes /probe/pose once it has the robot's state.
        let first = from_msg(&poses.recv().await.pose).unwrap();
        let (d, th) = first.distance(&psl);
        assert!(d < 1e-3 && th < 1f64.to_radians(), "the robot starts at the initial pose: {d} m {th} rad");
        let mut log = vec![];
        for (k, target) in targets.iter().enumerate() {
            let msg = PoseStamped { header: Header::new(me.now(), "lbr_link_0"), pose: to_msg(target) };
            target_pub.publish(msg).unwrap();
            let t0 = Instant::now();
            loop {
                let p = from_msg(&poses.recv().await.pose).unwrap();
                let (d, th) = p.distance(target);
                if d <= 1e-3 && th <= 1f64.to_radians() {
                    log.push((k, t0.elapsed().as_secs_f64(), d, th.to_degrees()));
                    // And it stays there.
                    let settle = Instant::now();
                    while settle.elapsed() < Duration::from_millis(300) {
                        let (d, th) = from_msg(&poses.recv().await.pose).unwrap().distance(target);
                        assert!(d <= 1e-3 && th <= 1f64.to_radians(), "target {k}: drifted to {d} m / {th} rad");
                    }
                    break;
                }
                assert!(t0.elapsed() < Duration::from_secs(15), "target {k}: still {d} m / {}° away", th.to_degrees());
            }
        }
        log
    })
    .await;
    let log = match result {
        Ok(l) => l,
        Err(_) => {
            let (e1, e2) = (stop(sim), stop(cmd));
            panic!("timed out\nsim_probe: {e1}\nimpedance_command: {e2}");
        }
    };
    eprintln!("converged: {log:?}");
    // The latched robot description is the shipped URDF, and it parses (urdf-rs) into the chain.
    let urdf = tokio::time::timeout(Duration::from_secs(10), description.recv()).await.expect("/robot_description");
    let file =
        std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../urdf/iiwa7_probe.urdf"))
            .unwrap();
    assert_eq!(urdf.data, file);
    let chain = sononav_kinematics::Chain::from_urdf_str(&urdf.data, "lbr_link_0", "lbr_link_ee", "probe").unwrap();
    assert_eq!(chain, sononav_kinematics::Chain::iiwa7_probe());
    // Joint states name lbr_A1…lbr_A7 and put the probe where /probe/pose says.
    let js = tokio::time::timeout(Duration::from_secs(10), joint_states.recv()).await.expect("/joint_states");
    assert_eq!(js.name, (1..=7).map(|i| format!("lbr_A{i}")).collect::<Vec<_>>());
    let q: [f64; 7] = js.position.clone().try_into().unwrap();
    assert!(chain.within_limits(&q));
    // tf2: lbr_link_0 → … → lbr_link_7 (/tf) → lbr_link_ee → probe (/tf_static) equals
    // /probe/pose at the same stamp.
    // (sim_probe latches lbr_link_0 → patient on /tf_static too.)
    let fixed = tokio::time::timeout(Duration::from_secs(10), async {
        loop {
            let m = tf_static.recv().await;
            if m.transforms.iter().any(|t| t.child_frame_id == "probe") {
                return m;
            }
        }
    })
    .await
    .expect("/tf_static with the probe");
    let pose_msg = tokio::time::timeout(Duration::from_secs(5), poses.recv()).await.expect("/probe/pose");
    let stamp = pose_msg.header.stamp;
    let moving = tokio::time::timeout(Duration::from_secs(5), async {
        loop {
            let m = tf.recv().await;
            if m.transforms.first().is_some_and(|t| t.header.stamp == stamp) {
                return m;
            }
        }
    })
    .await
    .expect("a /tf message stamped as /probe/pose");
    let mut frame = "lbr_link_0".to_string();
    let mut chain_pose = Pose::new(Mat3::IDENTITY, [0.0; 3]);
    for t in moving.transforms.iter().chain(&fixed.transforms) {
        assert_eq!(t.header.frame_id, frame, "the tree is one chain");
        let (v, q) = (t.transform.translation, t.transform.rotation);
        let link =
            Pose::from_position_quat([v.x, v.y, v.z], sim_probe::Quat { w: q.w, x: q.x, y: q.y, z: q.z }).unwrap();
        chain_pose = chain_pose.compose(&link);
        frame = t.child_frame_id.clone();
    }
    assert_eq!(frame, "probe");
    let (d, th) = chain_pose.distance(&from_msg(&pose_msg.pose).unwrap());
    assert!(d <= 1e-6 && th <= 1e-6, "TF chain vs /probe/pose: {d} m, {th} rad");
    // Each accepted target was also offered to Cartesian-pose drivers.
    let mut forwarded = vec![];
    while let Some(p) = cartesian.try_recv() {
        forwarded.push(from_msg(&p.pose).unwrap());
    }
    assert_eq!(forwarded.len(), targets.len());
    for (f, t) in forwarded.iter().zip(&targets) {
        assert!(f.distance(t).0 < 1e-12);
    }

    // The robot stops publishing its state: the command node holds within its timeout
    // (0.1 s), measured from the last pose it derived from a state to the hold report.
    let sim_err = stop(sim);
    let hold = tokio::time::timeout(Duration::from_secs(5), async {
        let mut last_pose = Instant::now();
        loop {
            tokio::select! {
                _ = poses.recv() => last_pose = Instant::now(),
                s = status.recv() => {
                    if s.state == ScanStatus::STATE_HOLDING {
                        return (s, last_pose.elapsed());
                    }
                }
            }
        }
    })
    .await;
    let cmd_err = stop(cmd);
    let (hold, after) =
        hold.unwrap_or_else(|_| panic!("no hold reported\nsim_probe: {sim_err}\nimpedance_command: {cmd_err}"));
    assert!(hold.detail.contains("/lbr/state"), "{}", hold.detail);
    eprintln!("hold reported {:.3} s after the last state", after.as_secs_f64());
    assert!(after < Duration::from_millis(250), "hold reported {after:?} after the last state (timeout 100 ms)");
    assert!(!cmd_err.contains("panicked") && !sim_err.contains("panicked"));
}
