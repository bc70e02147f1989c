//! The guard and the commander over random inputs: nothing unsafe is ever emitted, every
//! joint step respects the velocity limit at the command rate, stale state holds, and the
//! lbr_fri_idl wire layouts are byte-exact.

#![allow(clippy::needless_range_loop)]

use impedance_command::{CommandConfig, Commander, Reject, Tick};
use sononav_kinematics::{Chain, Joints, Mat3, Pose};
use sononav_msgs::lbr_fri_idl::{LBRState, LBRWrenchCommand};

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// A probe pointing down over the patient area, in joint space.
fn probe_down(c: &Chain) -> Joints {
    let target = Pose::new(Mat3::from_columns([-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]), [0.45, 0.0, 0.15]);
    c.ik(&target, &[0.0, 0.7, 0.0, -1.5, 0.0, 0.95, 0.0], &Default::default()).unwrap()
}

fn assert_safe(c: &Chain, cfg: &CommandConfig, cmd: &LBRWrenchCommand, prev: &Joints) {
    let dt = 1.0 / cfg.rate_hz;
    for i in 0..7 {
        let v = cmd.joint_position[i];
        assert!(v.is_finite() && v >= c.joints[i].lower && v <= c.joints[i].upper, "joint {i} = {v}");
        let step = (v - prev[i]).abs();
        assert!(step <= c.joints[i].velocity * cfg.velocity_fraction * dt * (1.0 + 1e-9), "joint {i} step {step}");
    }
    let f = cmd.wrench[..3].iter().map(|x| x * x).sum::<f64>().sqrt();
    let t = cmd.wrench[3..].iter().map(|x| x * x).sum::<f64>().sqrt();
    assert!(cmd.wrench.iter().all(|x| x.is_finite()) && f <= cfg.guard.max_force_n && t <= cfg.guard.max_torque_nm);
}

#[test]
fn nothing_unsafe_is_ever_emitted_over_100k_random_targets_and_states() {
    let chain = Chain::iiwa7_probe();
    let cfg = CommandConfig::default();
    let mut cmdr = Commander::new(chain.clone(), cfg.clone()).unwrap();
    let mut rng = Lcg(3);
    let home = probe_down(&chain);
    let mut measured = home;
    let mut now: i64 = 1_000_000_000;
    let mut prev: Option<Joints> = None;
    let (mut accepted, mut rejected, mut held, mut sent) = (0, 0, 0, 0);
    let dt_ns = (1e9 / cfg.rate_hz) as i64;
    for n in 0..100_000 {
        // States: mostly the last command (a tracking robot), sometimes noisy, NaN or missing.
        match n % 1000 {
            0 | 500 => {
                let mut bad = measured;
                bad[(n / 500) % 7] = f64::NAN;
                assert!(cmdr.on_state(bad, now).is_err());
            }
            1..=899 => {
                if let Some(p) = prev {
                    measured = std::array::from_fn(|i| p[i] + rng.range(-1e-4, 1e-4));
                }
                let _ = cmdr.on_state(measured, now);
            }
            _ => {} // 200 ms without state: after the 100 ms timeout the commander must hold
        }
        // Targets: near the probe (reachable), far, tilted, outside the box, or NaN.
        let cur = chain.fk(&measured);
        let target = match n % 7 {
            0 => Pose::new(cur.rotation, [f64::NAN, 0.0, 0.0]),
            1 => Pose::new(
                Mat3::from_axis_angle([1.0, 0.0, 0.0], rng.range(0.6, 3.0)).mul(&cur.rotation),
                cur.translation,
            ),
            2 => Pose::new(cur.rotation, [rng.range(-2.0, 2.0), rng.range(-2.0, 2.0), rng.range(-1.0, 2.0)]),
            _ => {
                let d = [rng.range(-0.02, 0.02), rng.range(-0.02, 0.02), rng.range(-0.01, 0.01)];
                let r = Mat3::from_axis_angle(
                    [rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), rng.range(-1.0, 1.0)],
                    rng.range(0.0, 0.15),
                );
                Pose::new(r.mul(&cur.rotation), sononav_kinematics::geom::add(cur.translation, d))
            }
        };
        {
            match cmdr.on_target(&target, now) {
                Ok(q) => {
                    accepted += 1;
                    assert!(chain.within_limits(&q));
                    let tilt = chain.fk(&q).tilt().to_degrees();
                    assert!(tilt <= cfg.guard.max_tilt_deg + 1e-6, "accepted a {tilt}° target");
                }
                Err(_) => rejected += 1,
            }
        }
        now += dt_ns;
        match cmdr.tick(now) {
            Tick::Idle => {}
            Tick::Command(c) | Tick::Hold(c, _) if prev.is_none() => prev = Some(c.joint_position),
            Tick::Command(c) => {
                assert_safe(&chain, &cfg, &c, &prev.unwrap());
                prev = Some(c.joint_position);
                sent += 1;
            }
            Tick::Hold(c, why) => {
                assert_safe(&chain, &cfg, &c, &prev.unwrap());
                assert!(c.wrench == [0.0; 6]);
                assert!(matches!(
                    why,
                    Reject::Stale(..) | Reject::NoState | Reject::JointStep(..) | Reject::JointLimit(..)
                ));
                prev = Some(c.joint_position);
                held += 1;
            }
        }
    }
    eprintln!("targets accepted {accepted}, rejected {rejected}; commands {sent}, holds {held}");
    assert_eq!(accepted + rejected, 100_000);
    assert!(accepted > 10_000 && rejected > 10_000 && sent > 50_000 && held > 1000);
}

#[test]
fn stale_state_holds_within_the_timeout_and_resumes_on_fresh_state() {
    let chain = Chain::iiwa7_probe();
    let cfg = CommandConfig::default();
    let mut cmdr = Commander::new(chain.clone(), cfg.clone()).unwrap();
    let q = probe_down(&chain);
    assert_eq!(cmdr.tick(0), Tick::Idle, "nothing is sent before the first state");
    cmdr.on_state(q, 0).unwrap();
    let goal =
        Pose::new(chain.fk(&q).rotation, sononav_kinematics::geom::add(chain.fk(&q).translation, [0.01, 0.0, 0.0]));
    cmdr.on_target(&goal, 1_000_000).unwrap();
    assert!(matches!(cmdr.tick(2_000_000), Tick::Command(_)));
    // 100 ms timeout: at 120 ms without state the commander holds and says why.
    match cmdr.tick(120_000_000) {
        Tick::Hold(_, Reject::Stale(age, _)) => assert!(age > 0.1),
        other => panic!("{other:?}"),
    }
    assert!(cmdr.on_target(&goal, 121_000_000).is_err(), "no new target on stale state");
    cmdr.on_state(q, 130_000_000).unwrap();
    assert!(matches!(cmdr.tick(131_000_000), Tick::Command(_)));
    // Bad configurations are refused.
    assert!(Commander::new(chain.clone(), CommandConfig { rate_hz: 0.0, ..cfg.clone() }).is_err());
    assert!(Commander::new(chain, CommandConfig { contact_force_n: 100.0, ..cfg }).is_err());
}

#[test]
fn contact_force_points_along_the_probe_axis() {
    let chain = Chain::iiwa7_probe();
    let cmdr = Commander::new(chain, CommandConfig::default()).unwrap();
    // Default calibration: probe z = flange z, on the flange axis: 5 N along z, no torque.
    assert_eq!(cmdr.contact_wrench(), [0.0, 0.0, 5.0, 0.0, 0.0, 0.0]);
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
