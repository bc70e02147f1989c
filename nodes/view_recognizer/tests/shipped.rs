//! The shipped v2 weights on an unseen subject: the first inter-subject test volume of the v2
//! patients (subject 14), built by the dataset protocol, classified by the weights in models/.
//! `sononav evaluate-recognizer` is the full measurement (all 8 inter-subject volumes).

use sim_probe::benchmark::{Split, volumes};
use sim_probe::{ImagingParams, Phantom, PhantomModel, PhantomSize, PhantomSpec};
use view_recognizer::dataset::{BACKGROUND_CAP, Protocol, build_volume};
use view_recognizer::model::Net;
use view_recognizer::train::{confusion, shipped};

#[test]
fn shipped_weights_recognize_an_unseen_subject() {
    let spec = PhantomSpec { model: PhantomModel::V2, ..volumes(Split::Inter, 0, PhantomSize::Full)[0] };
    assert_eq!((spec.subject, spec.session), (14, 0));
    let ph = Phantom::generate(&spec).unwrap();
    let ds = build_volume(&ph, &Protocol::default(), &ImagingParams::default(), Some(BACKGROUND_CAP), 0, 0);
    let c = ds.counts();
    assert!(c.iter().all(|&n| n > 0), "every class present: {c:?}");
    // Measured 2026-12-24: 0.867 (the default, no MSF: 11 of 400 backgrounds called TSP) and
    // 0.709 (MSF); the retired v1 weights scored 0.23–0.25 on v2 images.
    for (name, min_f1) in [(view_recognizer::train::DEFAULT_WEIGHTS, 0.82), ("v2_cpu_msf", 0.65)] {
        let net = Net::load(&shipped(name), tch::Device::Cpu).unwrap();
        let m = confusion(&net, &ds);
        let f1 = m.macro_scores().f1;
        eprintln!("{name}: macro F1 {f1:.3} on v2 subject 14 session 0\n{}", m.markdown());
        assert!(f1 >= min_f1, "{name}: macro F1 {f1:.3} < {min_f1}");
    }
}

#[test]
fn missing_or_damaged_weights_are_clear_errors() {
    let dir = std::env::temp_dir().join(format!("vr_shipped_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let e = Net::load(&dir.join("absent"), tch::Device::Cpu).err().unwrap();
    assert!(e.to_string().contains("absent.yaml"), "{e}");
    std::fs::write(dir.join("bad.yaml"), "arch: resnet\ninput: 75\n").unwrap();
    let e = Net::load(&dir.join("bad"), tch::Device::Cpu).err().unwrap();
    assert!(e.to_string().contains("bad.yaml"), "{e}");
    std::fs::copy(shipped("v2_cpu_msf").with_extension("yaml"), dir.join("w.yaml")).unwrap();
    std::fs::write(dir.join("w.safetensors"), b"\x08\x00\x00\x00\x00\x00\x00\x00{}").unwrap();
    assert!(Net::load(&dir.join("w"), tch::Device::Cpu).is_err(), "weights without the tensors");
    std::fs::remove_dir_all(&dir).ok();
}
