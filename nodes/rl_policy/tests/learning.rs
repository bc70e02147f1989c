//! A short DQN run learns: on the same seeded starts, the trained greedy policy collects a
//! higher mean return than uniformly random actions (fails if it does not).

use rl_policy::dqn::{DqnConfig, Policy, train};
use rl_policy::env::{EnvConfig, NavEnv};
use rl_policy::sonoqnet::NetConfig;
use sim_probe::noise::Rng;
use sim_probe::{Action, Phantom, PhantomSize, PhantomSpec, StdView};

fn mean_return(env: &mut NavEnv, starts: u64, mut pick: impl FnMut(&[u8], &mut Rng) -> usize) -> f64 {
    let mut rng = Rng::new(11);
    let mut act_rng = Rng::new(12);
    let mut total = 0.0;
    for _ in 0..starts {
        let start = env.random_start(&mut rng);
        let mut obs = env.reset_at(start);
        loop {
            let (next, info) = env.step(Action::from_index(pick(&obs, &mut act_rng)).unwrap());
            total += info.reward;
            obs = next;
            if info.end.is_some() {
                break;
            }
        }
    }
    total / starts as f64
}

#[test]
fn a_short_run_beats_random_actions() {
    let ph = Phantom::generate(&PhantomSpec { size: PhantomSize::Small, ..Default::default() }).unwrap();
    let env_cfg = EnvConfig { asr: true, obs_size: 30, confidence_downsample: 2, max_steps: 40, ..Default::default() };
    let cfg = DqnConfig {
        net: NetConfig { input: 30, width: 4, coord: false, prev_action: false, prev_actions: 1 },
        env: env_cfg,
        replay: 4_000,
        batch: 16,
        update_every: 2,
        target_every: 50,
        gamma: 0.9,
        supervised_updates: 300,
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
        aggregate: 0,
        aggregate_weight: 0.0,
        volumes: 1,
        envs: 1,
        seed: 5,
        log_every: 100,
    };
    let dir = std::env::temp_dir().join(format!("dqn_learns_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    train(&cfg, StdView::Psl, std::slice::from_ref(&ph), &dir, &Default::default()).unwrap();
    let policy = Policy::load(&dir.join("policy"), tch::Device::Cpu).unwrap();
    let eval_cfg = EnvConfig { stop_at_goal: false, ..env_cfg };
    let mut env = NavEnv::new(&ph, StdView::Psl, eval_cfg).unwrap();
    let random = mean_return(&mut env, 12, |_, r| (r.next_u64() % 10) as usize);
    let trained = mean_return(&mut env, 12, |o, _| policy.act(o).0);
    eprintln!("mean return over 12 seeded starts: trained {trained:.2}, random {random:.2}");
    assert!(trained > random + 1.0, "trained {trained:.2} vs random {random:.2}");
    std::fs::remove_dir_all(&dir).ok();
}
