//! The commander against an adversarial robot (proptest, shrinking): a robot that lags,
//! diverges from its command, restarts at another pose, drops, delays and reorders its
//! states, jumps its clock, leaves the commanding session, and pushes back; a node clock that
//! stops. The oracle is independent of the commander: it keeps the newest state delivered and
//! the clocks, and checks every published command against them — zero commands outside the
//! limits relative to the measured state, every hold with its reason.

#![allow(clippy::needless_range_loop)]

use impedance_command::guard::fri;
use impedance_command::{CommandConfig, Commander, Tick};
use proptest::prelude::*;
use sononav_kinematics::{Chain, Joints, Mat3, Pose};
use sononav_msgs::lbr_fri_idl::LBRState;
use std::collections::VecDeque;
use std::sync::OnceLock;

const DT_NS: i64 = 2_000_000;

#[derive(Debug, Clone)]
enum Ev {
    /// One control period: the robot moves, maybe publishes, the commander ticks.
    Tick,
    /// A target this far (m, rad) from the measured probe pose.
    Target([f64; 3], f64),
    /// The robot is somewhere else (a restart, a hand guide): these joint offsets (rad).
    Restart([f64; 7]),
    /// The robot drifts from its command by this much per period (rad), for a while.
    Diverge([f64; 7]),
    /// The robot's time constant (s): from crisp to sluggish.
    Lag(f64),
    /// The next n states are lost.
    Drop(u8),
    /// The next n states are held back, then delivered newest first.
    Delay(u8),
    /// The robot's clock jumps by this much (ms, either way).
    StampJump(i32),
    /// Session state, client command mode, safety state.
    Session(i8, i8, i8),
    /// The external force at the probe (N, up).
    Push(f64),
    /// The node's clock stops for n periods (wall time goes on).
    ClockStop(u8),
}

fn ev() -> impl Strategy<Value = Ev> {
    let small = -0.3f64..0.3;
    prop_oneof![
        30 => Just(Ev::Tick),
        6 => (prop::array::uniform3(-0.05f64..0.05), 0.0f64..0.6).prop_map(|(d, r)| Ev::Target(d, r)),
        1 => prop::array::uniform7(small).prop_map(Ev::Restart),
        1 => prop::array::uniform7(-0.01f64..0.01).prop_map(Ev::Diverge),
        1 => (0.001f64..0.5).prop_map(Ev::Lag),
        1 => (1u8..80).prop_map(Ev::Drop),
        1 => (1u8..30).prop_map(Ev::Delay),
        1 => (-300i32..300).prop_map(Ev::StampJump),
        1 => (prop_oneof![Just(4i8), 0i8..5], prop_oneof![Just(2i8), 0i8..5], prop_oneof![Just(0i8), 0i8..4])
            .prop_map(|(a, b, c)| Ev::Session(a, b, c)),
        1 => (0.0f64..40.0).prop_map(Ev::Push),
        1 => (1u8..100).prop_map(Ev::ClockStop),
    ]
}

fn chain() -> &'static Chain {
    static C: OnceLock<Chain> = OnceLock::new();
    C.get_or_init(Chain::iiwa7_probe)
}

fn home() -> Joints {
    static H: OnceLock<Joints> = OnceLock::new();
    *H.get_or_init(|| {
        let target =
            Pose::new(Mat3::from_columns([-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]), [0.45, 0.0, 0.15]);
        chain().ik(&target, &[0.0, 0.7, 0.0, -1.5, 0.0, 0.95, 0.0], &Default::default()).unwrap()
    })
}

/// The adversary: joints following the setpoint through a lag, a drift, its own clock.
struct Robot {
    q: Joints,
    setpoint: Option<Joints>,
    tau_s: f64,
    drift: [f64; 7],
    drift_left: u32,
    clock_offset_ns: i64,
    session: (i8, i8, i8),
    push_n: f64,
    drop: u32,
    delay: u32,
    held: Vec<LBRState>,
}

impl Robot {
    fn state(&self, node_now: i64) -> LBRState {
        let stamp = (node_now + self.clock_offset_ns).max(0);
        let j = chain().jacobian(&self.q);
        LBRState {
            session_state: self.session.0,
            client_command_mode: self.session.1,
            safety_state: self.session.2,
            time_stamp_sec: (stamp / 1_000_000_000) as u32,
            time_stamp_nano_sec: (stamp % 1_000_000_000) as u32,
            measured_joint_position: self.q,
            external_torque: std::array::from_fn(|i| j[2][i] * self.push_n),
            ..Default::default()
        }
    }
    fn step(&mut self, dt: f64) {
        if let Some(sp) = self.setpoint {
            let a = 1.0 - (-dt / self.tau_s).exp();
            for i in 0..7 {
                self.q[i] += a * (sp[i] - self.q[i]);
            }
        }
        if self.drift_left > 0 {
            self.drift_left -= 1;
            for i in 0..7 {
                self.q[i] += self.drift[i];
            }
        }
        let c = chain();
        for i in 0..7 {
            self.q[i] = self.q[i].clamp(c.joints[i].lower, c.joints[i].upper);
        }
    }
}

/// The oracle's view: the newest state delivered (by stamp) and when the node clock moved.
struct Oracle {
    newest: Option<LBRState>,
    clock_moved_wall: i64,
    last_sent: Option<Joints>,
    last_wrench: [f64; 6],
}

fn stamp(s: &LBRState) -> i64 {
    s.time_stamp_sec as i64 * 1_000_000_000 + s.time_stamp_nano_sec as i64
}

fn norm3(v: &[f64]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

#[derive(Debug, Default)]
struct Counts {
    commands: u64,
    holds: u64,
    silent: u64,
    refused_targets: u64,
}

fn run(events: &[Ev], counts: &mut Counts) -> Result<(), TestCaseError> {
    let cfg = CommandConfig::default();
    let g = &cfg.guard;
    let c = chain();
    let dt = 1.0 / cfg.rate_hz;
    let mut cmdr = Commander::new(c.clone(), cfg.clone()).unwrap();
    let mut robot = Robot {
        q: home(),
        setpoint: None,
        tau_s: 0.02,
        drift: [0.0; 7],
        drift_left: 0,
        clock_offset_ns: 0,
        session: (fri::COMMANDING_ACTIVE, fri::WRENCH, fri::NORMAL_OPERATION),
        push_n: 5.0,
        drop: 0,
        delay: 0,
        held: vec![],
    };
    let (mut node_now, mut wall) = (1_000_000_000i64, 1_000_000_000i64);
    // The clock counts as moving when the node starts.
    let mut o = Oracle { newest: None, clock_moved_wall: wall, last_sent: None, last_wrench: [0.0; 6] };
    let mut clock_stop = 0u32;
    let mut queue: VecDeque<LBRState> = VecDeque::new();
    let deliver = |s: LBRState, cmdr: &mut Commander, o: &mut Oracle| {
        cmdr.on_state(&s).expect("states in the limits are accepted");
        if o.newest.as_ref().is_none_or(|n| stamp(&s) >= stamp(n)) {
            o.newest = Some(s);
        }
    };
    // Every event list ends with a few periods so late events are exercised.
    let tail = [Ev::Tick, Ev::Tick, Ev::Tick];
    for e in events.iter().chain(&tail) {
        match e {
            Ev::Tick => {
                wall += DT_NS;
                if clock_stop > 0 {
                    clock_stop -= 1;
                } else {
                    node_now += DT_NS;
                    o.clock_moved_wall = wall;
                }
                robot.step(dt);
                let s = robot.state(node_now);
                if robot.drop > 0 {
                    robot.drop -= 1;
                } else if robot.delay > 0 {
                    robot.delay -= 1;
                    robot.held.push(s);
                    if robot.delay == 0 {
                        queue.extend(robot.held.drain(..).rev());
                    }
                } else {
                    queue.push_back(s);
                }
                while let Some(s) = queue.pop_front() {
                    deliver(s, &mut cmdr, &mut o);
                }
                let tick = cmdr.tick(node_now, wall);
                // Independent freshness: the newest state by stamp, the node's clock.
                let fresh = o.newest.as_ref().filter(|s| {
                    let age = (node_now - stamp(s)) as f64 / 1e9;
                    (0.0..=g.state_timeout_s).contains(&age)
                        && (wall - o.clock_moved_wall) as f64 / 1e9 <= g.state_timeout_s
                        && s.session_state == fri::COMMANDING_ACTIVE
                        && s.client_command_mode == fri::WRENCH
                        && s.safety_state == fri::NORMAL_OPERATION
                });
                let sent = match &tick {
                    Tick::Idle => {
                        prop_assert!(o.newest.is_none(), "idle with a state");
                        None
                    }
                    Tick::Silent(_) => {
                        counts.silent += 1;
                        None
                    }
                    Tick::Command(cmd) => {
                        counts.commands += 1;
                        let s =
                            fresh.ok_or_else(|| TestCaseError::fail("a command without a fresh commanding state"))?;
                        let f = impedance_command::guard::external_wrench(
                            c,
                            &s.measured_joint_position,
                            &s.external_torque,
                        )
                        .map(|w| norm3(&w[..3]))
                        .unwrap_or(f64::INFINITY);
                        prop_assert!(f <= g.max_contact_force_n + 1e-6, "a command while the contact force is {f} N");
                        for i in 0..7 {
                            let d = (cmd.joint_position[i] - s.measured_joint_position[i]).abs();
                            let max = c.joints[i].velocity * cfg.velocity_fraction * dt + g.tracking_margin_rad;
                            prop_assert!(d <= max * (1.0 + 1e-9), "joint {i}: {d} rad from the measured (limit {max})");
                        }
                        Some(cmd.clone())
                    }
                    Tick::Hold(cmd, _why) => {
                        counts.holds += 1;
                        // No new motion: the last setpoint, or (fresh) near the measured joints.
                        let keeps = o.last_sent == Some(cmd.joint_position)
                            || o.newest.as_ref().is_some_and(|s| s.measured_joint_position == cmd.joint_position);
                        prop_assert!(keeps, "a hold that moves: {:?}", cmd.joint_position);
                        prop_assert!(
                            norm3(&cmd.wrench[..3]) <= norm3(&o.last_wrench[..3]) + 1e-9,
                            "a hold that adds force"
                        );
                        Some(cmd.clone())
                    }
                };
                if let Some(cmd) = sent {
                    for i in 0..7 {
                        let v = cmd.joint_position[i];
                        prop_assert!(
                            v.is_finite() && v >= c.joints[i].lower && v <= c.joints[i].upper,
                            "joint {i} = {v}"
                        );
                    }
                    let w = cmd.wrench;
                    prop_assert!(w.iter().all(|v| v.is_finite()));
                    prop_assert!(norm3(&w[..3]) <= g.max_force_n && norm3(&w[3..]) <= g.max_torque_nm);
                    let d: Vec<f64> = w.iter().zip(&o.last_wrench).map(|(a, b)| a - b).collect();
                    prop_assert!(norm3(&d[..3]) <= g.max_force_rate_n_s * dt * (1.0 + 1e-6), "force step {d:?}");
                    prop_assert!(norm3(&d[3..]) <= g.max_torque_rate_nm_s * dt * (1.0 + 1e-6), "torque step {d:?}");
                    o.last_sent = Some(cmd.joint_position);
                    o.last_wrench = w;
                    robot.setpoint = Some(cmd.joint_position);
                }
            }
            Ev::Target(d, r) => {
                let p = c.fk(&robot.q);
                let rot = Mat3::from_axis_angle([0.3, -0.5, 0.8], *r).mul(&p.rotation);
                let t = Pose::new(rot, sononav_kinematics::geom::add(p.translation, *d));
                if cmdr.on_target(&t, node_now, wall).is_err() {
                    counts.refused_targets += 1;
                }
            }
            Ev::Restart(off) => {
                for i in 0..7 {
                    robot.q[i] = (home()[i] + off[i]).clamp(c.joints[i].lower, c.joints[i].upper);
                }
            }
            Ev::Diverge(d) => {
                robot.drift = *d;
                robot.drift_left = 50;
            }
            Ev::Lag(t) => robot.tau_s = *t,
            Ev::Drop(n) => robot.drop = *n as u32,
            Ev::Delay(n) => robot.delay = *n as u32,
            Ev::StampJump(ms) => robot.clock_offset_ns += *ms as i64 * 1_000_000,
            Ev::Session(a, b, s) => robot.session = (*a, *b, *s),
            Ev::Push(f) => robot.push_n = *f,
            Ev::ClockStop(n) => clock_stop = *n as u32,
        }
    }
    Ok(())
}

#[test]
fn no_command_leaves_the_limits_of_the_measured_state_against_an_adversarial_robot() {
    let cases = std::env::var("SONONAV_ADVERSARIAL_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(100_000);
    let mut runner = proptest::test_runner::TestRunner::new_with_rng(
        ProptestConfig { cases, failure_persistence: None, ..ProptestConfig::default() },
        proptest::test_runner::TestRng::from_seed(proptest::test_runner::RngAlgorithm::ChaCha, &[7; 32]),
    );
    let counts = std::cell::RefCell::new(Counts::default());
    let result = runner.run(&prop::collection::vec(ev(), 1..20), |events| run(&events, &mut counts.borrow_mut()));
    let counts = counts.into_inner();
    eprintln!("{cases} cases: {counts:?}");
    if let Err(e) = result {
        panic!("{e}");
    }
    // The adversary reached every branch: commands, holds and refused targets all happened.
    let n = cases as u64;
    assert!(counts.commands > 5 * n && counts.holds > n && counts.refused_targets > n / 2, "{counts:?}");
}
