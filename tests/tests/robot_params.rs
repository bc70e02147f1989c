//! `ros2 param set` on a running impedance_command, over loopback DDS (the rcl_interfaces
//! services `ros2 param` calls): a motion parameter is applied through the commander's own
//! validation and then used (the contact force it commands follows), an invalid value and a
//! read-only safety limit are refused with the reason, and the node keeps its old values.

use sim_probe::node::to_msg;
use sim_probe::phantom::{Phantom, PhantomSize, PhantomSpec};
use sim_probe::{Pose, ProbeKinematics, StdView};
use sononav_integration_tests::{Reap, loopback_env, robot_sim_args, workspace_bin};
use sononav_msgs::geometry_msgs::PoseStamped;
use sononav_msgs::lbr_fri_idl::LBRWrenchCommand;
use sononav_msgs::std_msgs::Header;
use sononav_runtime::{DiscoveryConfig, ParamValue, RosArgs, RosNode, qos};
use std::process::Command;
use std::time::Duration;

const DOMAIN: u16 = 77;
const T: Duration = Duration::from_secs(10);

fn spawn(bin: &str, args: &[String]) -> Reap {
    Reap(
        Command::new(workspace_bin(bin))
            .envs(loopback_env(DOMAIN))
            .args(args)
            .stderr(
                std::fs::File::create(
                    std::env::temp_dir().join(format!("robot_params_{}_{bin}.log", std::process::id())),
                )
                .unwrap(),
            )
            .spawn()
            .unwrap(),
    )
}

/// The force (N) of the commands from now on, once it has settled (20 in a row within 1 mN).
async fn settled_force(cmds: &sononav_runtime::Subscription<LBRWrenchCommand>) -> f64 {
    // What was queued before now is not the answer.
    while cmds.try_recv().is_some() {}
    let mut last = f64::NAN;
    let mut same = 0;
    loop {
        let c = cmds.recv().await;
        let f = c.wrench[..3].iter().map(|v| v * v).sum::<f64>().sqrt();
        same = if (f - last).abs() < 1e-3 { same + 1 } else { 0 };
        last = f;
        if same >= 20 {
            return f;
        }
    }
}

async fn get(me: &mut RosNode, name: &str) -> ParamValue {
    me.parameter_of("/impedance_command", name, T).await.unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn param_set_is_applied_and_used_or_refused_with_the_reason() {
    let ph = Phantom::generate(&PhantomSpec { size: PhantomSize::Small, ..Default::default() }).unwrap();
    let dir = std::env::temp_dir().join(format!("robot_params_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let vol = dir.join("patient.mha");
    sim_probe::io::write_volume(&vol, &ph.volume, true).unwrap();
    let psl = ph.view(StdView::Psl);
    let (q, t) = (psl.quat(), psl.translation);
    let _sim = spawn("sim_probe", &robot_sim_args(&vol, t, [q.x, q.y, q.z, q.w]));
    let _cmd = spawn("impedance_command", &["--ros-args".into(), "-p".into(), "rate_hz:=250.0".into()]);
    let disc = DiscoveryConfig { domain_id: DOMAIN, localhost_only: true };
    let (mut me, _) = RosNode::start_in(&disc, "param_check", RosArgs::default(), &()).unwrap();
    let cmds = me.subscription::<LBRWrenchCommand>("/lbr/command/wrench", qos::sensor_data()).unwrap();
    let target = me.publisher::<PoseStamped>("/probe/target_pose", qos::reliable()).unwrap();
    let node = "/impedance_command";

    tokio::time::timeout(Duration::from_secs(60), async {
        // Commanding with the start-up contact force.
        let f0 = settled_force(&cmds).await;
        eprintln!("commanding at {f0} N");
        assert!((f0 - 5.0).abs() < 1e-6, "start-up contact force {f0} N");
        assert_eq!(get(&mut me, "contact_force_n").await, ParamValue::Double(5.0));
        eprintln!("got a parameter");

        // A read-only safety limit: refused, with the reason; the value stays.
        let r = me.set_parameter_of(node, "guard.max_force_n", &ParamValue::Double(1000.0), T).await.unwrap();
        let reason = r.expect_err("a safety limit cannot be raised on a running node");
        assert!(reason.0.contains("read-only"), "{reason}");
        assert_eq!(get(&mut me, "guard.max_force_n").await, ParamValue::Double(15.0));

        // A live parameter with a value its validation refuses: the reason names the bound.
        let r = me.set_parameter_of(node, "contact_force_n", &ParamValue::Double(40.0), T).await.unwrap();
        let reason = r.expect_err("40 N is above the guard's force bounds");
        assert!(reason.0.contains("contact_force_n"), "{reason}");
        assert_eq!(get(&mut me, "contact_force_n").await, ParamValue::Double(5.0));
        // Wrong type: refused too.
        let r = me.set_parameter_of(node, "contact_force_n", &ParamValue::String("lots".into()), T).await.unwrap();
        assert!(r.is_err());

        // Applied and used: the commanded contact force ramps to the new value.
        me.set_parameter_of(node, "contact_force_n", &ParamValue::Double(3.0), T).await.unwrap().unwrap();
        assert_eq!(get(&mut me, "contact_force_n").await, ParamValue::Double(3.0));
        eprintln!("set contact_force_n");
        let f1 = settled_force(&cmds).await;
        assert!((f1 - 3.0).abs() < 1e-6, "after the change the node commands {f1} N");

        // And a motion parameter: with velocity_fraction 0.1 no joint moves faster than 10 %
        // of its limit towards a new target.
        me.set_parameter_of(node, "velocity_fraction", &ParamValue::Double(0.1), T).await.unwrap().unwrap();
        let kin = ProbeKinematics::new(ph.skin.clone());
        let goal = kin.on_skin(&Pose::new(psl.rotation, [t[0], t[1] + 0.02, 0.0]));
        let msg = PoseStamped { header: Header::new(me.now(), "lbr_link_0"), pose: to_msg(&goal) };
        let chain = sononav_kinematics::Chain::iiwa7_probe();
        let mut ratios = vec![];
        let mut prev: Option<LBRWrenchCommand> = None;
        // Sent again every 100 ms until the motion shows (the subscription may match late).
        let mut resend = tokio::time::interval(Duration::from_millis(100));
        // Until the probe has arrived (50 periods without motion).
        let mut still = 0;
        while ratios.is_empty() || still < 50 {
            tokio::select! {
                _ = resend.tick(), if ratios.is_empty() => target.publish(msg.clone()).unwrap(),
                c = cmds.recv() => {
                    if let Some(p) = prev {
                        let r = (0..7)
                            .map(|i| (c.joint_position[i] - p.joint_position[i]).abs() / (chain.joints[i].velocity / 250.0))
                            .fold(0.0, f64::max);
                        if r > 1e-6 {
                            ratios.push(r);
                        }
                        still = if r > 1e-6 { 0 } else { still + 1 };
                    }
                    prev = Some(c);
                }
            }
        }
        assert!(ratios.len() >= 20, "only {} periods of motion", ratios.len());
        ratios.sort_by(f64::total_cmp);
        // The median period moves the leading joint at the limit; a lost message doubles one.
        let median = ratios[ratios.len() / 2];
        eprintln!("{} periods of motion, median step {median:.4} × the velocity limit", ratios.len());
        assert!((median - 0.1).abs() < 0.01, "median step {median} × the velocity limit per period");
    })
    .await
    .expect("timed out");
}
