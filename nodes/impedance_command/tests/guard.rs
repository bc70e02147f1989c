//! The gate, state field by state field: a robot that is not commanding, a state stale by its
//! stamp or stamped in the future, a stopped sim clock and an excessive contact force each
//! give nothing beyond a hold, with the reason; stale → fresh restarts from the measured
//! joints; the contact force ramps; the external-wrench estimate inverts Jᵀ; and the
//! lbr_fri_idl wire layouts are byte-exact.

#![allow(clippy::needless_range_loop)]

use impedance_command::commander::state_stamp_ns;
use impedance_command::guard::{external_wrench, joint_allowance};
use impedance_command::{CommandConfig, Commander, Reject, Tick};

mod common;

use common::{probe_down, state};
use sononav_kinematics::{Chain, Joints, Pose};
use sononav_msgs::lbr_fri_idl::{LBRState, LBRWrenchCommand};

const MS: i64 = 1_000_000;

/// A commander that has a goal 1 cm away and is commanding at t = 10 ms (node = wall time).
fn commanding() -> (Commander, Joints) {
    let chain = Chain::iiwa7_probe();
    let q = probe_down(&chain);
    let mut c = Commander::new(chain.clone(), CommandConfig::default()).unwrap();
    assert_eq!(c.tick(0, 0), Tick::Idle, "nothing is sent before the first state");
    c.on_state(&state(q, 0)).unwrap();
    let p = chain.fk(&q);
    let goal = Pose::new(p.rotation, sononav_kinematics::geom::add(p.translation, [0.01, 0.0, 0.0]));
    c.on_target(&goal, MS, MS).unwrap();
    c.on_state(&state(q, 8 * MS)).unwrap();
    assert!(matches!(c.tick(10 * MS, 10 * MS), Tick::Command(_)));
    (c, q)
}

/// The tick is a hold at the last setpoint or the measured joints, with no new force.
fn assert_hold(t: Tick, want: fn(&Reject) -> bool, what: &str) -> LBRWrenchCommand {
    match t {
        Tick::Hold(c, why) => {
            assert!(want(&why), "{what}: held for {why}");
            c
        }
        other => panic!("{what}: {other:?}"),
    }
}

#[test]
fn each_state_field_that_forbids_commanding_gives_a_hold_and_its_reason() {
    type Case = (&'static str, fn(&mut LBRState), fn(&Reject) -> bool);
    let cases: [Case; 4] = [
        ("session not commanding", |s| s.session_state = 3, |r| matches!(r, Reject::NotCommanding(3, 2, 0))),
        ("position command mode", |s| s.client_command_mode = 1, |r| matches!(r, Reject::NotCommanding(4, 1, 0))),
        ("safety stop", |s| s.safety_state = 2, |r| matches!(r, Reject::NotCommanding(4, 2, 2))),
        (
            "excessive external force",
            |s| {
                let chain = Chain::iiwa7_probe();
                let j = chain.jacobian(&s.measured_joint_position);
                // 30 N pushing the probe up: τ = Jᵀ F.
                s.external_torque = std::array::from_fn(|i| j[2][i] * 30.0);
            },
            |r| matches!(r, Reject::ExternalForce(f, _) if (*f - 30.0).abs() < 1e-6),
        ),
    ];
    for (what, edit, want) in cases {
        let (mut c, q) = commanding();
        let sent = c.last_command().unwrap();
        let mut s = state(q, 11 * MS);
        edit(&mut s);
        c.on_state(&s).unwrap();
        let cmd = assert_hold(c.tick(12 * MS, 12 * MS), want, what);
        // No new motion: the last setpoint, or the measured joints when the state is fresh.
        assert!(cmd.joint_position == sent || cmd.joint_position == q, "{what}: the hold moved");
        assert!(c.on_target(&c.chain().fk(&q), 13 * MS, 13 * MS).is_err() || what.contains("force"));
        // Holding the whole time, the force only ramps down.
        let mut f_prev = f64::INFINITY;
        for k in 0..50 {
            let t = (14 + k) * MS;
            let mut s = state(q, t - MS);
            edit(&mut s);
            c.on_state(&s).unwrap();
            let cmd = assert_hold(c.tick(t, t), want, what);
            let f = cmd.wrench[..3].iter().map(|v| v * v).sum::<f64>().sqrt();
            assert!(f <= f_prev + 1e-12, "{what}: force rose to {f}");
            f_prev = f;
        }
        assert!(f_prev < 1e-9, "{what}: the contact force is ramped off ({f_prev} N left)");
    }
}

#[test]
fn a_state_stale_by_its_stamp_or_from_the_future_holds() {
    let (mut c, q) = commanding();
    // The state's own stamp is 8 ms; at 120 ms it is stale though it has just arrived.
    c.on_state(&state(q, 8 * MS)).unwrap();
    assert_hold(c.tick(120 * MS, 120 * MS), |r| matches!(r, Reject::Stale(a, _) if *a > 0.1), "stale");
    assert!(matches!(c.on_target(&c.chain().fk(&q), 121 * MS, 121 * MS), Err(Reject::Stale(..))));
    // A state stamped 50 ms ahead of the node's clock: a negative age is not fresh.
    let (mut c, q) = commanding();
    c.on_state(&state(q, 70 * MS)).unwrap();
    assert_hold(
        c.tick(20 * MS, 20 * MS),
        |r| matches!(r, Reject::FutureState(a) if (*a - 0.05).abs() < 1e-9),
        "future",
    );
    // An older state delivered late does not replace the newer one.
    let (mut c, q) = commanding();
    c.on_state(&state(q, 30 * MS)).unwrap();
    c.on_state(&state(q, 5 * MS)).unwrap();
    assert!(matches!(c.tick(31 * MS, 31 * MS), Tick::Command(_)));
}

#[test]
fn a_stopped_sim_clock_stops_commands() {
    let (mut c, q) = commanding();
    // /clock stops at 20 ms; the robot keeps stamping states with that time; wall time goes on.
    let mut last = Tick::Idle;
    for k in 0..100 {
        c.on_state(&state(q, 20 * MS)).unwrap();
        last = c.tick(20 * MS, (20 + 2 * k) * MS);
        if k * 2 < 100 {
            assert!(matches!(last, Tick::Command(_)), "within the timeout: {last:?}");
        }
    }
    assert_hold(last, |r| matches!(r, Reject::ClockStopped(s) if *s > 0.1), "stopped clock");
}

#[test]
fn after_a_stale_period_commands_restart_from_the_measured_joints() {
    let (mut c, q) = commanding();
    for k in 0..20 {
        let t = (12 + 2 * k) * MS;
        c.on_state(&state(q, t - MS)).unwrap();
        assert!(matches!(c.tick(t, t), Tick::Command(_)));
    }
    // The state stops for 300 ms; meanwhile the arm is moved by hand by 0.2 rad on joint 0.
    assert!(matches!(c.tick(400 * MS, 400 * MS), Tick::Hold(_, Reject::Stale(..))));
    let mut moved = q;
    moved[0] += 0.2;
    c.on_state(&state(moved, 401 * MS)).unwrap();
    let chain = Chain::iiwa7_probe();
    let cfg = CommandConfig::default();
    match c.tick(402 * MS, 402 * MS) {
        Tick::Command(cmd) => {
            for i in 0..7 {
                let d = (cmd.joint_position[i] - moved[i]).abs();
                assert!(
                    d <= joint_allowance(&chain, &cfg.guard, i, 0.002, cfg.velocity_fraction)
                        - cfg.guard.tracking_margin_rad
                        + 1e-9,
                    "joint {i}: {d} rad from the measured joint"
                );
            }
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn the_contact_force_ramps_on_at_the_rate_limit_and_points_along_the_probe() {
    let chain = Chain::iiwa7_probe();
    let q = probe_down(&chain);
    let cfg = CommandConfig::default();
    let mut c = Commander::new(chain, cfg.clone()).unwrap();
    // Default calibration: probe z = flange z, on the flange axis: 5 N along z, no torque.
    assert_eq!(c.contact_wrench(), [0.0, 0.0, 5.0, 0.0, 0.0, 0.0]);
    let mut f = vec![];
    for k in 0..100 {
        let t = (k + 1) * 2 * MS;
        c.on_state(&state(q, t - MS)).unwrap();
        match c.tick(t, t) {
            Tick::Command(cmd) => f.push(cmd.wrench[2]),
            other => panic!("{other:?}"),
        }
    }
    let step = cfg.guard.max_force_rate_n_s * 0.002;
    assert!((f[0] - step).abs() < 1e-6 && (f[9] - 10.0 * step).abs() < 1e-5, "{:?}", &f[..10]);
    assert!(f.windows(2).all(|w| w[1] - w[0] <= step + 1e-12));
    assert!((f[99] - 5.0).abs() < 1e-12, "reaches the contact force: {}", f[99]);
}

#[test]
fn the_external_wrench_estimate_inverts_the_jacobian_transpose() {
    let chain = Chain::iiwa7_probe();
    let q = probe_down(&chain);
    let j = chain.jacobian(&q);
    let w = [1.5, -2.0, 7.0, 0.1, -0.3, 0.2];
    let tau: [f64; 7] = std::array::from_fn(|i| (0..6).map(|r| j[r][i] * w[r]).sum());
    let got = external_wrench(&chain, &q, &tau).unwrap();
    for r in 0..6 {
        assert!((got[r] - w[r]).abs() < 1e-9, "{got:?} vs {w:?}");
    }
    assert_eq!(state_stamp_ns(&state(q, 1_234_567_890_123)), 1_234_567_890_123);
}

#[test]
fn bad_configurations_and_changes_are_refused_with_the_reason() {
    let chain = Chain::iiwa7_probe();
    let cfg = CommandConfig::default();
    assert!(Commander::new(chain.clone(), CommandConfig { rate_hz: 0.0, ..cfg.clone() }).is_err());
    let e = Commander::new(chain.clone(), CommandConfig { contact_force_n: 100.0, ..cfg.clone() }).err().unwrap();
    assert!(e.to_string().contains("contact_force_n"), "{e}");
    let mut g = cfg.guard.clone();
    g.state_timeout_s = f64::NAN;
    assert!(Commander::new(chain.clone(), CommandConfig { guard: g, ..cfg.clone() }).is_err());
    let mut c = Commander::new(chain, cfg.clone()).unwrap();
    assert!(c.set_config(CommandConfig { velocity_fraction: 2.0, ..cfg.clone() }).is_err());
    assert_eq!(c.config().velocity_fraction, cfg.velocity_fraction, "a refused change leaves the old value");
    c.set_config(CommandConfig { velocity_fraction: 0.25, ..cfg.clone() }).unwrap();
    assert_eq!(c.config().velocity_fraction, 0.25);
    assert!(c.set_config(CommandConfig { rate_hz: 250.0, ..cfg }).is_err(), "the rate is fixed");
}

#[test]
fn lbr_fri_idl_wire_layouts_are_byte_exact() {
    // LBRWrenchCommand: float64[7] joint_position, float64[6] wrench.
    let cmd = LBRWrenchCommand {
        joint_position: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0],
        wrench: [0.5, -0.5, 5.0, 0.0, 0.1, -0.1],
    };
    let mut want = vec![0u8, 1, 0, 0];
    for v in cmd.joint_position.iter().chain(&cmd.wrench) {
        want.extend_from_slice(&v.to_le_bytes());
    }
    assert_eq!(sononav_msgs::encode(&cmd).unwrap(), want);
    assert_eq!(want.len(), 4 + 13 * 8);
    // LBRState: float64 sample_time, 8 × int8, 2 × uint32, 5 × float64[7], float64.
    let s = LBRState {
        sample_time: 0.002,
        session_state: 4,
        connection_quality: 3,
        safety_state: -1,
        operation_mode: 2,
        drive_state: 1,
        client_command_mode: 3,
        overlay_type: 1,
        control_mode: 2,
        time_stamp_sec: 1_700_000_000,
        time_stamp_nano_sec: 123,
        measured_joint_position: [0.1; 7],
        measured_torque: [0.2; 7],
        commanded_torque: [0.3; 7],
        external_torque: [0.4; 7],
        ipo_joint_position: [0.5; 7],
        tracking_performance: 0.9,
    };
    let mut want = vec![0u8, 1, 0, 0];
    want.extend_from_slice(&0.002f64.to_le_bytes());
    want.extend_from_slice(&[4, 3, 0xff, 2, 1, 3, 1, 2]);
    want.extend_from_slice(&1_700_000_000u32.to_le_bytes());
    want.extend_from_slice(&123u32.to_le_bytes());
    for v in [0.1f64, 0.2, 0.3, 0.4, 0.5] {
        for _ in 0..7 {
            want.extend_from_slice(&v.to_le_bytes());
        }
    }
    want.extend_from_slice(&0.9f64.to_le_bytes());
    assert_eq!(sononav_msgs::encode(&s).unwrap(), want);
    assert_eq!(sononav_msgs::decode::<LBRState>(&want).unwrap(), s);
    // The .msg definitions these layouts mirror.
    let def = sononav_msgs::schema::definition("lbr_fri_idl/msg/LBRWrenchCommand").unwrap();
    assert!(def.contains("float64[7] joint_position") && def.contains("float64[6] wrench"));
}
