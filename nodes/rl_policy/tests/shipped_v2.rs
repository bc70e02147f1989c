//! The shipped v2 policies (models/rl_policy/v2/): each loads, is the view its name says, reads
//! the heading its training config gave it, and ships with that config, its log and curves;
//! `chosen.txt` names the run and update of each.
use rl_policy::dqn::{DqnConfig, Policy};
use sim_probe::StdView;
use std::path::Path;

#[test]
fn each_shipped_v2_policy_loads_as_its_view_with_its_training_config() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/rl_policy/v2");
    let chosen = std::fs::read_to_string(dir.join("chosen.txt")).expect("chosen.txt");
    for view in StdView::ALL {
        let name = format!("{}_asr", view.name().to_lowercase());
        let policy = Policy::load(&dir.join(&name), tch::Device::Cpu).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(policy.meta.view, view, "{name}");
        let text = std::fs::read_to_string(dir.join(format!("{name}_train_config.yaml"))).expect("its config");
        let cfg: DqnConfig = serde_yaml::from_str(&text).unwrap_or_else(|e| panic!("{name}_train_config.yaml: {e}"));
        assert!(cfg.env.asr && cfg.env.heading && policy.meta.net.heading, "{name}: shadow reward and heading");
        assert_eq!(cfg.net, policy.meta.net, "{name}: the config's net is the shipped one");
        for f in ["train.csv", "train.log", "curves.png"] {
            assert!(dir.join(format!("{name}_{f}")).is_file(), "{name}_{f}");
        }
        let line = chosen.lines().find(|l| l.starts_with(&format!("{}:", view.name().to_lowercase())));
        assert!(line.is_some_and(|l| l.contains(" update ")), "chosen.txt names {name}: {chosen}");
    }
}

/// The policies without the shadow reward (the ablation's `rl` rows): each loads as its view,
/// ships with its log, and was trained exactly as its view's shadow-reward policy but for the
/// reward's shadow term.
#[test]
fn each_shipped_v2_policy_without_the_shadow_reward_differs_from_its_pair_only_in_the_reward() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/rl_policy/v2");
    let chosen = std::fs::read_to_string(dir.join("chosen.txt")).expect("chosen.txt");
    let config = |name: &str| -> DqnConfig {
        let text = std::fs::read_to_string(dir.join(format!("{name}_train_config.yaml"))).expect("its config");
        serde_yaml::from_str(&text).unwrap_or_else(|e| panic!("{name}_train_config.yaml: {e}"))
    };
    let mut found = 0;
    for view in StdView::ALL {
        let name = format!("{}_noasr", view.name().to_lowercase());
        if !dir.join(format!("{name}.yaml")).is_file() {
            continue;
        }
        found += 1;
        let policy = Policy::load(&dir.join(&name), tch::Device::Cpu).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(policy.meta.view, view, "{name}");
        let cfg = config(&name);
        assert!(!cfg.env.asr && cfg.net == policy.meta.net, "{name}: no shadow reward, the shipped net");
        let pair = config(&format!("{}_asr", view.name().to_lowercase()));
        let as_pair = DqnConfig { env: rl_policy::env::EnvConfig { asr: true, ..cfg.env }, ..cfg.clone() };
        assert_eq!(as_pair, pair, "{name}: the same recipe as its shadow-reward pair");
        for f in ["train.csv", "train.log", "curves.png"] {
            assert!(dir.join(format!("{name}_{f}")).is_file(), "{name}_{f}");
        }
        assert!(chosen.lines().any(|l| l.starts_with(&format!("{name}:")) && l.contains(" update ")), "{chosen}");
    }
    assert_eq!(found, 3, "every view ships without the shadow reward too");
}
