//! A short DQN run learns: on the supervised policy's own episodes the trained greedy policy
//! picks the supervised action far more often than any constant action would, and on the same
//! seeded starts it ends nearer the goal than uniformly random actions (fails if not).

use rl_policy::dqn::{DqnConfig, Policy, train};
use rl_policy::env::{EnvConfig, NavEnv};
use rl_policy::sonoqnet::NetConfig;
use sim_probe::noise::Rng;
use sim_probe::{Action, Phantom, PhantomSize, PhantomSpec, StdView};

/// Mean return and mean final distance to the goal (mm) over `starts` seeded starts.
fn mean_return(env: &mut NavEnv, starts: u64, mut pick: impl FnMut(&[u8], &mut Rng) -> usize) -> (f64, f64) {
    let mut rng = Rng::new(11);
    let mut act_rng = Rng::new(12);
    let (mut total, mut dist) = (0.0, 0.0);
    for _ in 0..starts {
        let start = env.random_start(&mut rng);
        let mut obs = env.reset_at(start);
        loop {
            let (next, info) = env.step(Action::from_index(pick(&obs, &mut act_rng)).unwrap());
            total += info.reward;
            obs = next;
            if info.end.is_some() {
                dist += info.d * 1000.0;
                break;
            }
        }
    }
    (total / starts as f64, dist / starts as f64)
}

/// How often `pick` chooses the supervised policy's action on the states of the supervised
/// policy's own episodes from `starts` seeded starts, and how often the best constant action
/// would (the supervised policy's most frequent action: the baseline to beat).
fn agreement(env: &mut NavEnv, starts: u64, mut pick: impl FnMut(&[u8]) -> usize) -> (f64, f64) {
    let mut rng = Rng::new(13);
    let (mut same, mut n) = (0usize, 0usize);
    let mut hist = [0usize; 10];
    for _ in 0..starts {
        let start = env.random_start(&mut rng);
        let mut obs = env.reset_at(start);
        loop {
            let expert = env.supervised_action();
            same += usize::from(pick(&obs) == expert.index());
            hist[expert.index()] += 1;
            n += 1;
            let (next, info) = env.step(expert);
            obs = next;
            if info.end.is_some() {
                break;
            }
        }
    }
    (same as f64 / n as f64, *hist.iter().max().unwrap() as f64 / n as f64)
}

/// The short run's settings: 30 × 30 images, a net of width 4, 800 supervised updates and
/// 100 self-generated ones on the small phantom.
fn short_run() -> DqnConfig {
    let env_cfg = EnvConfig {
        asr: true,
        obs_size: 30,
        confidence_downsample: 2,
        step: scan_model::StepConfig { max_steps: 40, ..Default::default() },
        ..Default::default()
    };
    DqnConfig {
        net: NetConfig { input: 30, width: 4, coord: false, prev_action: false, prev_actions: 1, heading: false },
        env: env_cfg,
        replay: 4_000,
        batch: 16,
        update_every: 2,
        target_every: 50,
        gamma: 0.9,
        supervised_updates: 800,
        supervised_lr: 2e-3,
        updates: 100,
        eps_start: 0.3,
        eps_end: 0.1,
        eps_steps: 200,
        lr_schedule: vec![(0, 1e-3)],
        margin_weight: 1.0,
        margin: 0.8,
        prev_dropout: 0.0,
        turn_above_deg: 0.0,
        aggregate: 2_000,
        aggregate_weight: 1.0,
        dagger: 0.0,
        dagger_from: 0,
        volumes: 1,
        extra_subjects: 0,
        envs: 1,
        // LEARN_SEED=N checks another seed (5–8 all pass, 2026-12-20).
        seed: std::env::var("LEARN_SEED").map_or(5, |s| s.parse().unwrap()),
        log_every: 100,
    }
}

#[test]
fn a_short_run_beats_random_actions() {
    let ph = Phantom::generate(&PhantomSpec { size: PhantomSize::Small, ..Default::default() }).unwrap();
    let cfg = short_run();
    let env_cfg = cfg.env;
    let dir = std::env::temp_dir().join(format!("dqn_learns_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    train(&cfg, StdView::Psl, std::slice::from_ref(&ph), &dir, &Default::default()).unwrap();
    let policy = Policy::load(&dir.join("policy"), tch::Device::Cpu).unwrap();
    let eval_cfg = EnvConfig { stop_at_goal: false, ..env_cfg };
    let mut env = NavEnv::new(&ph, StdView::Psl, eval_cfg).unwrap();
    let random = mean_return(&mut env, 12, |_, r| (r.next_u64() % 10) as usize);
    let trained = mean_return(&mut env, 12, |o, _| policy.act(o).0);
    eprintln!("over 12 seeded starts: trained {trained:.2?}, random {random:.2?} (mean return, final mm)");
    let (agree, constant) = agreement(&mut env, 12, |o| policy.act(o).0);
    eprintln!(
        "agreement with the supervised policy on its own episodes: {agree:.3} (best constant action {constant:.3})"
    );
    // The return over 12 starts swings with the training seed (it was the old criterion and
    // passed by the seed's luck); imitating the expert on its own states does not.
    assert!(agree > constant + 0.1, "agreement {agree:.3} vs the best constant action's {constant:.3}");
    assert!(trained.1 < random.1, "final distance: trained {trained:.2?} vs random {random:.2?}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_heading_net_turns_the_short_way_by_the_heading() {
    let ph = Phantom::generate(&PhantomSpec { size: PhantomSize::Small, ..Default::default() }).unwrap();
    let mut cfg = short_run();
    cfg.net.heading = true;
    cfg.env.heading = true;
    // The turn is learnt in the supervised phase; a shorter run keeps the suite's time (it
    // runs beside the other learning test).
    cfg.supervised_updates = 300;
    cfg.updates = 20;
    let dir = std::env::temp_dir().join(format!("dqn_heading_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    train(&cfg, StdView::Psl, std::slice::from_ref(&ph), &dir, &Default::default()).unwrap();
    let policy = Policy::load(&dir.join("policy"), tch::Device::Cpu).unwrap();
    assert!(policy.meta.net.heading);
    let mut env = NavEnv::new(&ph, StdView::Psl, EnvConfig { stop_at_goal: false, ..cfg.env }).unwrap();
    let goal = env.goal;
    let fl = cfg.env.frame_len();
    // At the goal turned by ±ψ: the short way back is the other sign (the supervised policy's
    // turn, the truth here). Which of RZ+ / RZ− does the net rank higher?
    let turn = |q: &[f32]| if q[Action::RotZPos.index()] > q[Action::RotZNeg.index()] { 1 } else { -1 };
    let (mut right, mut followed, mut n) = (0, 0, 0);
    for deg in [20.0, 35.0, 50.0, 65.0, 80.0, 100.0, 120.0, 140.0] {
        // Each pose's observation and the supervised policy's turn there.
        let at: Vec<(Vec<u8>, i32)> = [deg, -deg]
            .iter()
            .map(|&d: &f64| {
                let o = env.reset_at(goal.compose(&Action::RotZPos.transform(0.0, d.to_radians())));
                let want = match env.supervised_action() {
                    Action::RotZPos => 1,
                    Action::RotZNeg => -1,
                    other => panic!("the supervised policy turns first at {d}°, not {other:?}"),
                };
                (o, want)
            })
            .collect();
        for (i, (o, want)) in at.iter().enumerate() {
            let want = *want;
            right += usize::from(turn(&policy.act(o).1) == want);
            // The same images with the other pose's heading bytes: the turn should follow them.
            let mut swapped = o.clone();
            for f in 0..4 {
                swapped[f * fl + fl - 1] = at[1 - i].0[f * fl + fl - 1];
            }
            followed += usize::from(turn(&policy.act(&swapped).1) == -want);
            n += 1;
        }
    }
    eprintln!("short turn {right}/{n}; with the other heading, the other turn {followed}/{n}");
    assert!(right * 10 >= n * 9, "the heading net turned the short way {right}/{n} times");
    assert!(followed * 4 >= n * 3, "the turn followed the heading {followed}/{n} times");
    std::fs::remove_dir_all(&dir).ok();
}
