//! The `sononav` CLI as a user runs it.

use std::process::Command;

fn sononav(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sononav")).args(args).output().unwrap()
}

fn shared(rel: &str) -> Option<std::path::PathBuf> {
    sononav_msgs::testdata::shared(rel)
}

#[test]
fn confidence_command_writes_the_official_map() {
    let (Some(png), Some(reference)) =
        (shared("confidence_map/neck_input.png"), shared("confidence_map/neck_result.npy"))
    else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("sononav-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("neck.npy");
    let preview = dir.join("neck.png");
    let o = sononav(&[
        "confidence",
        png.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--gamma",
        "0.03",
        "--png",
        preview.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let ours = confidence_map::npy::read(std::fs::File::open(&out).unwrap()).unwrap();
    let theirs = confidence_map::npy::read(std::fs::File::open(reference).unwrap()).unwrap();
    assert_eq!((ours.rows, ours.cols), (theirs.rows, theirs.cols));
    let d = ours.data.iter().zip(&theirs.data).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(d <= 1e-6, "max abs difference {d}");
    let png = confidence_map::png_gray::read(&preview).unwrap();
    assert_eq!((png.height, png.width), (ours.rows, ours.cols));
    assert_eq!(png.data[0], 255.0);
}

#[test]
fn confidence_command_bad_input_is_a_clear_error() {
    let dir = std::env::temp_dir().join(format!("sononav-cli-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let not_png = dir.join("not.png");
    std::fs::write(&not_png, b"hello").unwrap();
    let out = dir.join("o.npy");
    for (input, expect) in [
        ("/nonexistent/in.png", "cannot open /nonexistent/in.png"),
        (not_png.to_str().unwrap(), "is not a readable PNG"),
    ] {
        let o = sononav(&["confidence", input, "--out", out.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains(expect), "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn msgs_schema_prints_the_rosbag2_text() {
    let Some(reference) = shared("ros2/ros2msg_schemas/sensor_msgs__msg__Image.ros2msg") else { return };
    let o = sononav(&["msgs", "schema", "sensor_msgs/msg/Image"]);
    assert!(o.status.success());
    assert_eq!(String::from_utf8(o.stdout).unwrap(), std::fs::read_to_string(reference).unwrap());
    let o = sononav(&["msgs", "schema", "nope/msg/Nothing"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("msgs list"));
    let o = sononav(&["msgs", "list"]);
    let list = String::from_utf8(o.stdout).unwrap();
    assert!(list.contains("lbr_fri_idl/msg/LBRWrenchCommand") && list.contains("sononav_msgs/action/AcquireView_Goal"));
}

#[test]
fn bag_info_lists_the_third_party_bag_and_reports_damage() {
    let Some(dir) = shared("ros2/spine_phantom_tracked_3frames_bag") else { return };
    let o = sononav(&["bag", "info", dir.to_str().unwrap()]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("Topic: /us/image | Type: sensor_msgs/msg/Image | Count: 3"), "{out}");
    assert!(out.contains("Topic: /us/probe_to_tracker | Type: geometry_msgs/msg/PoseStamped | Count: 3"), "{out}");
    assert!(out.contains("Messages:          6"), "{out}");
    // A truncated copy: the intact messages are listed, the damage named, exit status 1.
    let file = sononav_bag::resolve_mcap(&dir).unwrap();
    let bytes = std::fs::read(file).unwrap();
    let cut = std::env::temp_dir().join(format!("sononav-cut-{}.mcap", std::process::id()));
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let o = sononav(&["bag", "info", cut.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("is damaged"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn phantom_command_writes_volume_views_and_previews() {
    let dir = std::env::temp_dir().join(format!("sononav-phantom-{}", std::process::id()));
    let o = sononav(&[
        "phantom",
        "--model",
        "v1",
        "--seed",
        "3",
        "--subject",
        "1",
        "--session",
        "2",
        "--size",
        "small",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["phantom.mha", "views.yaml", "PSL.png", "PSAP.png", "TSP.png", "views.png"] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    let vol = sim_probe::io::read_volume(&dir.join("phantom.mha")).unwrap();
    assert_eq!(vol.dims, [175, 200, 138]);
    let views: sim_probe::phantom::ViewsFile =
        serde_yaml::from_str(&std::fs::read_to_string(dir.join("views.yaml")).unwrap()).unwrap();
    assert_eq!((views.seed, views.subject, views.session, views.target_level.as_str()), (3, 1, 2, "L3-L4"));
    // The poses are the generator's own, in metres, with unit quaternions.
    let ph = sim_probe::Phantom::generate(&sim_probe::PhantomSpec {
        seed: 3,
        subject: 1,
        session: 2,
        size: sim_probe::PhantomSize::Small,
        target_level: 3,
        ..Default::default()
    })
    .unwrap();
    assert_eq!(views.views.len(), 3);
    for (v, e) in &views.views {
        let p = e.to_pose().unwrap();
        let (d, th) = p.distance(&ph.view(*v));
        assert!(d < 1e-9 && th < 1e-6, "{v:?}");
    }
    // PNG previews are 150×150 8-bit grey.
    let img = confidence_map::png_gray::read(&dir.join("TSP.png")).unwrap();
    assert_eq!((img.width, img.height), (150, 150));
    // Bad arguments are refused.
    let o = sononav(&["phantom", "--size", "huge", "--out", dir.to_str().unwrap()]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("huge"));
    let o = sononav(&["phantom", "--size", "small"]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--out"));
    let o = sononav(&["phantom", "--model", "v3", "--out", dir.to_str().unwrap()]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("v3"));
}

#[test]
fn phantom_command_writes_a_v2_patient_that_reads_back_with_its_views() {
    let dir = std::env::temp_dir().join(format!("sononav-phantom-v2-{}", std::process::id()));
    let o = sononav(&["phantom", "--model", "v2", "--size", "small", "--subject", "4", "--out", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let vol = sim_probe::io::read_volume(&dir.join("phantom.mha")).unwrap();
    assert_eq!(vol.dims, [175, 250, 138], "T12 to the sacrum at 1 mm");
    let views: sim_probe::phantom::ViewsFile =
        serde_yaml::from_str(&std::fs::read_to_string(dir.join("views.yaml")).unwrap()).unwrap();
    assert_eq!(views.model, sim_probe::PhantomModel::V2);
    let spec = sim_probe::PhantomSpec {
        subject: 4,
        size: sim_probe::PhantomSize::Small,
        model: sim_probe::PhantomModel::V2,
        ..Default::default()
    };
    let ph = sim_probe::Phantom::generate(&spec).unwrap();
    assert_eq!(ph.volume.to_u8(), vol.to_u8(), "the file holds the generator's bytes");
    for (v, e) in &views.views {
        let (d, th) = e.to_pose().unwrap().distance(&ph.view(*v));
        assert!(d < 1e-9 && th < 1e-6, "{v:?}");
    }
}

#[test]
fn phantom_compare_writes_a_figure_beside_the_plus_reconstruction() {
    let Some(recon) = shared("plus/SpinePhantomFreehandReconstructed.mha") else { return };
    let dir = std::env::temp_dir().join(format!("sononav-compare-{}", std::process::id()));
    let o =
        sononav(&["phantom", "--size", "small", "--compare", recon.to_str().unwrap(), "--out", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let fig = confidence_map::png_gray::read(&dir.join("phantom_vs_volume.png")).unwrap();
    assert_eq!((fig.width, fig.height), (3 * 150 + 16, 3 * 150 + 16));
    // The bottom row (PLUS's volume) holds real data.
    let bottom = &fig.data[(2 * 154 + 4) * fig.width..];
    assert!(bottom.iter().filter(|&&v| v > 20.0).count() > 5_000);
}

#[test]
fn bench_slice_runs_and_reports_the_ratio() {
    let o = sononav(&["bench", "slice", "--small", "--slices", "400"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("action walk") && out.contains("random") && out.contains('×'), "{out}");
}

/// A bag of `n` 64×48 mono8 frames on /us/image (stamps 1 s apart from 50 s).
fn image_bag(path: &std::path::Path, n: usize) {
    use sononav_msgs::builtin_interfaces::Time;
    use sononav_msgs::sensor_msgs::Image;
    use sononav_msgs::std_msgs::Header;
    let mut w = sononav_bag::BagWriter::create(path).unwrap();
    w.add_topic_for::<Image>("/us/image", &sononav_bag::qos_yaml(false, 5)).unwrap();
    for i in 0..n {
        // Speckle-like noise, so that zstd cannot squeeze the bag into a single chunk.
        let px: Vec<u8> = (0..64 * 48u64)
            .map(|k| {
                ((k + 1)
                    .wrapping_mul(0x9e37_79b9_7f4a_7c15)
                    .wrapping_add((i as u64).wrapping_mul(0xbf58_476d_1ce4_e5b9))
                    >> 56) as u8
            })
            .collect();
        let img = Image::mono8(Header::new(Time { sec: 50 + i as i32, nanosec: 0 }, "probe"), 64, 48, px);
        w.write("/us/image", 1_000_000_000 * (50 + i as u64), &img).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn replay_runs_a_bag_through_the_confidence_map_deterministically() {
    use sononav_msgs::sensor_msgs::Image;
    let dir = std::env::temp_dir().join(format!("sononav-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let input = dir.join("in.mcap");
    image_bag(&input, 400);
    let (o1, o2) = (dir.join("out1.mcap"), dir.join("out2.mcap"));
    for o in [&o1, &o2] {
        let r =
            sononav(&["bag", "replay", input.to_str().unwrap(), "--through", "confidence", "-o", o.to_str().unwrap()]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    }
    let (a, b) = (sononav_bag::read(&o1).unwrap(), sononav_bag::read(&o2).unwrap());
    assert_eq!(a.messages.len(), 800);
    let data = |r: &sononav_bag::ReadResult| {
        r.messages.iter().map(|m| (m.topic.clone(), m.log_time_ns, m.data.clone())).collect::<Vec<_>>()
    };
    assert_eq!(data(&a), data(&b), "deterministic");
    // Each map is the core's map of that image, with the image's stamp.
    let inp = sononav_bag::read(&input).unwrap();
    let mut core = confidence_map::node::ConfidenceNode::new(confidence_map::Params::default()).unwrap();
    let maps: Vec<Image> =
        a.messages.iter().filter(|m| m.topic == "/us/confidence").map(|m| m.decode().unwrap()).collect();
    for (m, want) in inp.messages.iter().zip(&maps) {
        let got = core.process(&m.decode::<Image>().unwrap()).unwrap().confidence;
        assert_eq!(&got, want);
    }
    // Bad input: an unknown core, no image topic, a truncated bag (damage reported, intact part kept).
    let r = sononav(&["bag", "replay", input.to_str().unwrap(), "--through", "nope", "-o", o1.to_str().unwrap()]);
    assert!(!r.status.success() && String::from_utf8_lossy(&r.stderr).contains("nope"));
    let r = sononav(&["bag", "replay", input.to_str().unwrap(), "--topic", "/none", "-o", o1.to_str().unwrap()]);
    assert!(r.status.success() && String::from_utf8_lossy(&r.stderr).contains("0 image(s)"));
    let bytes = std::fs::read(&input).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let out = dir.join("cut_out.mcap");
    let r = sononav(&["bag", "replay", cut.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && !err.contains("panicked"), "{err}");
    let partial = sononav_bag::read(&out).unwrap();
    let n = partial.messages.len() / 2;
    assert!(n > 0 && n < 400, "{n} maps from the intact part");
    assert!(err.contains(&format!("the {n} intact image(s)")), "{err}");
    // A corrupted chunk in the middle: the same, nothing panics.
    let mut bad = bytes.clone();
    let mid = bad.len() / 2;
    for b in &mut bad[mid..mid + 64] {
        *b ^= 0xa5;
    }
    let corrupt = dir.join("corrupt.mcap");
    std::fs::write(&corrupt, &bad).unwrap();
    let r = sononav(&["bag", "replay", corrupt.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && !err.contains("panicked"), "{err}");
    let partial = sononav_bag::read(&out).unwrap();
    assert!(partial.messages.len() / 2 < 400 && !partial.messages.is_empty(), "{err}");
}

#[test]
fn record_and_play_refuse_bad_arguments_clearly() {
    let r = sononav(&["bag", "record", "-o", "/tmp/x.bag", "/us/image"]);
    assert!(!r.status.success() && String::from_utf8_lossy(&r.stderr).contains(".mcap"));
    let r = sononav(&["bag", "record", "-o", "/tmp/x.mcap", "/not/ours"]);
    assert!(!r.status.success() && String::from_utf8_lossy(&r.stderr).contains("pkg/msg/Type"));
    let r = sononav(&["bag", "record", "-o", "/tmp/x.mcap", "/x:foo_msgs/msg/Nope"]);
    assert!(!r.status.success() && String::from_utf8_lossy(&r.stderr).contains("foo_msgs/msg/Nope"));
    let r = sononav(&["bag", "record", "-o", "/tmp/x.mcap"]);
    assert!(!r.status.success() && String::from_utf8_lossy(&r.stderr).contains("--all"));
    let r = sononav(&["bag", "play", "/nonexistent.mcap"]);
    assert!(!r.status.success() && String::from_utf8_lossy(&r.stderr).contains("/nonexistent.mcap"));
    let r = sononav(&["bag", "play", "/tmp/whatever.mcap", "--rate", "0"]);
    assert!(!r.status.success() && String::from_utf8_lossy(&r.stderr).contains("--rate"));
    let r = sononav(&["bag", "play", "/tmp/whatever.mcap", "--remap", "a-b"]);
    assert!(!r.status.success() && String::from_utf8_lossy(&r.stderr).contains("FROM:=TO"));
}

#[test]
fn the_sample_bag_reads_intact_and_offline_replay_reproduces_its_live_maps() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let bag = root.join("bags/sim_probe_small_phantom.mcap");
    let r = sononav_bag::read(&bag).unwrap();
    assert!(r.damage.is_none());
    let info = sononav_bag::summarize(&r);
    assert_eq!(info.len(), 4);
    assert!(info.iter().all(|t| t.count == 29), "{info:?}");
    let out = std::env::temp_dir().join(format!("sononav-sample-replay-{}.mcap", std::process::id()));
    let o = sononav(&["bag", "replay", bag.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let replayed = sononav_bag::read(&out).unwrap();
    let maps = |r: &sononav_bag::ReadResult| {
        r.messages
            .iter()
            .filter(|m| m.topic == "/us/confidence")
            .map(|m| m.decode::<sononav_msgs::sensor_msgs::Image>().unwrap())
            .collect::<Vec<_>>()
    };
    // Offline through the core = what the live node published, stamp for stamp and byte for byte.
    assert_eq!(maps(&replayed), maps(&r));
}

#[test]
fn replay_through_the_recognizer_answers_every_image_with_its_stamp_deterministically() {
    use sononav_msgs::sensor_msgs::Image;
    use sononav_msgs::sononav_msgs::ViewRecognition;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let bag = root.join("bags/sim_probe_small_phantom.mcap");
    let dir = std::env::temp_dir().join(format!("sononav-rec-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (o1, o2) = (dir.join("a.mcap"), dir.join("b.mcap"));
    for o in [&o1, &o2] {
        let r =
            sononav(&["bag", "replay", bag.to_str().unwrap(), "--through", "recognizer", "-o", o.to_str().unwrap()]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    }
    let (a, b) = (sononav_bag::read(&o1).unwrap(), sononav_bag::read(&o2).unwrap());
    let payloads = |r: &sononav_bag::ReadResult| r.messages.iter().map(|m| m.data.clone()).collect::<Vec<_>>();
    assert_eq!(payloads(&a), payloads(&b), "deterministic");
    let input = sononav_bag::read(&bag).unwrap();
    let images: Vec<Image> =
        input.messages.iter().filter(|m| m.topic == "/us/image_raw").map(|m| m.decode().unwrap()).collect();
    let recs: Vec<ViewRecognition> = a.messages.iter().map(|m| m.decode().unwrap()).collect();
    assert_eq!(recs.len(), images.len());
    for (r, img) in recs.iter().zip(&images) {
        assert_eq!(r.header, img.header);
        assert!((r.probabilities.iter().sum::<f32>() - 1.0).abs() < 1e-4);
    }
    let r = sononav(&[
        "bag",
        "replay",
        bag.to_str().unwrap(),
        "--through",
        "recognizer",
        "--weights",
        "/nonexistent/w",
        "-o",
        o1.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && err.contains("/nonexistent/w.yaml") && !err.contains("panicked"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn train_policy_takes_further_subjects_and_refuses_too_many() {
    let dir = std::env::temp_dir().join(format!("sononav_extra_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.join("run");
    let o = out.to_str().unwrap();
    let cache = dir.join("cache");
    let c = cache.to_str().unwrap();
    let r = sononav(&["train-policy", "--view", "psl", "--size", "small", "--extra-subjects", "101", "--out", o]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && err.contains("100 further subjects"), "{err}");
    assert!(!out.exists(), "a refused run writes nothing");
    // One benchmark volume and one further subject: both are trained on, and the config says so.
    let r = sononav(&[
        "train-policy",
        "--view",
        "psl",
        "--size",
        "small",
        "--volumes",
        "1",
        "--extra-subjects",
        "1",
        "--supervised-updates",
        "3",
        "--dagger",
        "0.5",
        "--updates",
        "2",
        "--cache",
        c,
        "--out",
        o,
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success() && err.contains("on 2 volumes"), "{err}");
    let cfg = std::fs::read_to_string(out.join("train_config.yaml")).unwrap();
    assert!(cfg.contains("extra_subjects: 1"), "{cfg}");
    // DAgger's roll-in from a third of the supervised phase on, by default.
    assert!(cfg.contains("dagger: 0.5") && cfg.contains("dagger_from: 1"), "{cfg}");
    let o2 = dir.join("run2");
    let r = sononav(&[
        "train-policy",
        "--view",
        "psl",
        "--size",
        "small",
        "--dagger-from",
        "1",
        "--out",
        o2.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && err.contains("--dagger-from needs --dagger"), "{err}");
    assert!(!o2.exists(), "a refused run writes nothing");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn evaluate_on_the_retired_v1_models_says_what_to_pass() {
    let dir = std::env::temp_dir().join(format!("sononav_v1_eval_{}", std::process::id()));
    let o = dir.to_str().unwrap();
    for (method, flag) in [("rl+asr", "--policies"), ("supervised", "")] {
        let r = sononav(&[
            "evaluate",
            "--model",
            "v1",
            "--method",
            method,
            "--views",
            "psl",
            "--setting",
            "intra",
            "--size",
            "small",
            "--starts",
            "1",
            "--out",
            o,
        ]);
        let err = String::from_utf8_lossy(&r.stderr);
        if flag.is_empty() {
            // Methods without learned models still run on v1.
            assert!(r.status.success(), "{err}");
        } else {
            assert!(
                !r.status.success() && err.contains(flag) && err.contains("v1") && !err.contains("panicked"),
                "{err}"
            );
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}
