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
