//! Every parser against hostile bytes: MetaImage, NRRD and NIfTI files, PLUS device-set XML,
//! OpenIGTLink messages, MCAP bags, CDR messages, ROS 2 params files and URDF each get 10 000
//! seeded inputs — random bytes, and mutations of a valid sample (bytes flipped, ranges cut,
//! duplicated or truncated, numbers in the text replaced by huge, negative or NaN ones). Each
//! must return (an error or a value) without panicking; the caps on declared sizes keep the
//! allocations bounded (a parser that reserved what a header claims would abort here).
//! The launch-file parser has the same test in `nodes/sononav` (it lives in the binary).

const N: usize = 10_000;

/// xorshift64*: seeded, so a failure reproduces from its case number.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

const NUMBERS: [&str; 8] = ["99999999999999", "-1", "0", "NaN", "1e308", "-2147483648", "4294967296", "1.5"];

/// One hostile input: random bytes (1 in 8), else 1–4 mutations of `valid`.
fn hostile(valid: &[u8], r: &mut Rng) -> Vec<u8> {
    if r.below(8) == 0 {
        let n = r.below(600);
        return (0..n).map(|_| r.next() as u8).collect();
    }
    let mut b = valid.to_vec();
    for _ in 0..1 + r.below(4) {
        let len = b.len().max(1);
        match r.below(7) {
            0 => {
                // Flip a few bytes.
                for _ in 0..1 + r.below(8) {
                    let i = r.below(len);
                    if i < b.len() {
                        b[i] ^= 1 << r.below(8);
                    }
                }
            }
            1 => b.truncate(r.below(len)),
            2 => {
                let (i, n) = (r.below(len), r.below(64));
                b.drain(i.min(b.len())..(i + n).min(b.len()));
            }
            3 => {
                let (i, n) = (r.below(len), r.below(64));
                let chunk: Vec<u8> = b[i.min(b.len())..(i + n).min(b.len())].to_vec();
                let at = r.below(len).min(b.len());
                b.splice(at..at, chunk);
            }
            4 => {
                let i = r.below(len).min(b.len());
                b.splice(i..i, (0..r.below(16)).map(|_| r.next() as u8));
            }
            _ => {
                // Replace the k-th run of digits by a hostile number (headers are text).
                let runs: Vec<(usize, usize)> = {
                    let mut v = vec![];
                    let mut i = 0;
                    while i < b.len() {
                        if b[i].is_ascii_digit() {
                            let s = i;
                            while i < b.len() && (b[i].is_ascii_digit() || b[i] == b'.') {
                                i += 1;
                            }
                            v.push((s, i));
                        } else {
                            i += 1;
                        }
                    }
                    v
                };
                if !runs.is_empty() {
                    let (s, e) = runs[r.below(runs.len())];
                    b.splice(s..e, NUMBERS[r.below(NUMBERS.len())].bytes());
                }
            }
        }
    }
    b
}

/// Runs `parse` on N hostile inputs derived from `valid`; returns how many it accepted.
fn fuzz(what: &str, seed: u64, valid: &[u8], mut parse: impl FnMut(&[u8]) -> bool) -> usize {
    assert!(parse(valid), "{what}: the valid sample parses");
    let mut r = Rng(seed);
    let mut ok = 0;
    for case in 0..N {
        let input = hostile(valid, &mut r);
        let accepted = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| parse(&input)))
            .unwrap_or_else(|_| panic!("{what}: case {case} (seed {seed}) panicked on {} bytes", input.len()));
        ok += accepted as usize;
    }
    eprintln!("{what}: {N} hostile inputs, {ok} accepted, {} refused", N - ok);
    ok
}

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("fuzz_parsers_{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn volume_file(name: &str, compress: bool) -> Vec<u8> {
    let v =
        sim_probe::Volume::new([6, 5, 4], [0.5, 0.6, 0.7], [1.0, 2.0, 3.0], sim_probe::Voxels::U8((0..120).collect()))
            .unwrap();
    let p = tmp(name);
    sim_probe::io::write_volume(&p, &v, compress).unwrap();
    std::fs::read(&p).unwrap()
}

/// A volume format: the bytes written to a file of that name, then read back.
fn fuzz_volume(name: &str, seed: u64, compress: bool) {
    let valid = volume_file(name, compress);
    let path = tmp(&format!("case_{name}"));
    fuzz(name, seed, &valid, |b| {
        std::fs::write(&path, b).unwrap();
        sim_probe::io::read_volume(&path).is_ok()
    });
    let _ = std::fs::remove_file(&path);
}

#[test]
fn metaimage_files() {
    fuzz_volume("v.mha", 1, false);
    fuzz_volume("z.mha", 2, true);
}

#[test]
fn nrrd_files() {
    fuzz_volume("v.nrrd", 3, false);
    fuzz_volume("z.nrrd", 4, true);
}

#[test]
fn nifti_files() {
    fuzz_volume("v.nii", 5, false);
    fuzz_volume("z.nii.gz", 6, true);
}

#[test]
fn plus_device_set_xml() {
    let shared =
        std::env::var_os("SONONAV_SHARED_DATA").map(std::path::PathBuf::from).unwrap_or("../../shared/data".into());
    let p = shared.join("plus/PlusDeviceSet_SpinePhantomFreehandReconstructionOnly.xml");
    let valid = match std::fs::read(&p) {
        Ok(b) => b,
        Err(_) if std::env::var_os("CI").is_some() => panic!("{} is absent (CI set)", p.display()),
        Err(_) => {
            eprintln!("SKIPPED: {} is absent (set SONONAV_SHARED_DATA)", p.display());
            return;
        }
    };
    fuzz("PLUS device set", 7, &valid, |b| {
        let text = String::from_utf8_lossy(b);
        sim_probe::reconstruct::PlusConfig::parse(&text, "Probe").is_ok()
    });
}

#[test]
fn openigtlink_messages() {
    use us_image::igtl::{Image, Scalar, encode_image, read_message};
    let img = Image {
        components: 1,
        scalar: Scalar::U8,
        big_endian: true,
        ras: false,
        size: [8, 6, 1],
        matrix: [0.2, 0.0, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
        sub_offset: [0; 3],
        sub_size: [8, 6, 1],
        data: (0..48).collect(),
        metadata: vec![("probe".into(), "C5-1".into())],
    };
    for (version, seed) in [(1u16, 8u64), (2, 9)] {
        let valid = encode_image(&img, version, "Image_Reference", 42);
        fuzz(&format!("OpenIGTLink v{version}"), seed, &valid, |b| {
            let mut cur = std::io::Cursor::new(b);
            read_message(&mut cur).is_ok()
        });
    }
}

#[test]
fn mcap_bags() {
    let p = tmp("sample.mcap");
    {
        let mut w = sononav_bag::BagWriter::create(&p).unwrap();
        w.add_topic_for::<sononav_msgs::geometry_msgs::PoseStamped>("/probe/pose", &sononav_bag::qos_yaml(true, 10))
            .unwrap();
        for k in 0..3u64 {
            let msg = sononav_msgs::geometry_msgs::PoseStamped::default();
            w.write("/probe/pose", k * 1000, &msg).unwrap();
        }
        w.finish().unwrap();
    }
    let valid = std::fs::read(&p).unwrap();
    fuzz("MCAP bag", 10, &valid, |b| {
        sononav_bag::read_bytes(b)
            .map(|r| {
                r.damage.is_none()
                    && r.messages.iter().all(|m| m.decode::<sononav_msgs::geometry_msgs::PoseStamped>().is_ok())
            })
            .unwrap_or(false)
    });
}

/// A zstd bag whose chunk claims terabytes (or 900 MB from a few hundred bytes) when
/// uncompressed: damage reported quickly, nothing reserved.
#[test]
fn mcap_chunks_that_claim_huge_sizes_are_damage() {
    let p = tmp("bomb.mcap");
    {
        let mut w = sononav_bag::BagWriter::create(&p).unwrap();
        w.add_topic_for::<sononav_msgs::geometry_msgs::PoseStamped>("/probe/pose", &sononav_bag::qos_yaml(true, 10))
            .unwrap();
        w.write("/probe/pose", 1, &sononav_msgs::geometry_msgs::PoseStamped::default()).unwrap();
        w.finish().unwrap();
    }
    let valid = std::fs::read(&p).unwrap();
    // The first chunk record (opcode 0x06) after the magic; its uncompressed size is 25 bytes in.
    let mut at = 8;
    while valid[at] != 0x06 {
        at += 9 + u64::from_le_bytes(valid[at + 1..at + 9].try_into().unwrap()) as usize;
    }
    let compression_len = u32::from_le_bytes(valid[at + 37..at + 41].try_into().unwrap()) as usize;
    assert_eq!(&valid[at + 41..at + 41 + compression_len], b"zstd");
    for claim in [1u64 << 40, 900_000_000] {
        let mut b = valid.clone();
        b[at + 25..at + 33].copy_from_slice(&claim.to_le_bytes());
        let t = std::time::Instant::now();
        let r = sononav_bag::read_bytes(&b);
        assert!(t.elapsed().as_millis() < 500, "{claim}: {:?}", t.elapsed());
        let damage = r.map(|r| r.damage).unwrap_or_else(|e| Some(e.to_string()));
        eprintln!("{claim}: {damage:?}");
        assert!(damage.is_some(), "{claim}: no damage reported");
    }
}

#[test]
fn cdr_messages() {
    use sononav_msgs::{decode, encode};
    let img = sononav_msgs::sensor_msgs::Image::mono8(
        sononav_msgs::std_msgs::Header::new(sononav_msgs::builtin_interfaces::Time::from_nanos(5), "probe"),
        4,
        3,
        (0..12).collect(),
    );
    fuzz("CDR sensor_msgs/Image", 11, &encode(&img).unwrap(), |b| {
        decode::<sononav_msgs::sensor_msgs::Image>(b).is_ok()
    });
    let state = sononav_msgs::lbr_fri_idl::LBRState { session_state: 4, ..Default::default() };
    fuzz("CDR lbr_fri_idl/LBRState", 12, &encode(&state).unwrap(), |b| {
        decode::<sononav_msgs::lbr_fri_idl::LBRState>(b).is_ok()
    });
    let js = sononav_msgs::sensor_msgs::JointState {
        name: vec!["lbr_A1".into(), "lbr_A2".into()],
        position: vec![0.1, 0.2],
        ..Default::default()
    };
    fuzz("CDR sensor_msgs/JointState", 13, &encode(&js).unwrap(), |b| {
        decode::<sononav_msgs::sensor_msgs::JointState>(b).is_ok()
    });
}

#[derive(Debug, serde::Serialize, serde::Deserialize)]
struct Cfg {
    gain: f64,
    name: String,
    limits: Limits,
    steps: Vec<i64>,
}

#[derive(Debug, serde::Serialize, serde::Deserialize)]
struct Limits {
    tilt_deg: f64,
    on: bool,
}

#[test]
fn ros2_params_files() {
    let valid = b"/**:\n  ros__parameters:\n    use_sim_time: false\nfuzz_node:\n  ros__parameters:\n    gain: 2.5\n    name: probe\n    limits:\n      tilt_deg: 30.0\n      on: true\n    steps: [1, 2, 3]\n";
    let defaults = Cfg { gain: 1.0, name: "x".into(), limits: Limits { tilt_deg: 10.0, on: false }, steps: vec![] };
    let path = tmp("params.yaml");
    fuzz("ROS 2 params file", 14, valid, |b| {
        std::fs::write(&path, b).unwrap();
        let args = sononav_runtime::RosArgs::parse(["--ros-args", "--params-file", path.to_str().unwrap()]);
        args.is_ok_and(|a| sononav_runtime::params::resolve("/fuzz_node", &a, &defaults).is_ok())
    });
}

#[test]
fn urdf_files() {
    let valid = sononav_kinematics::chain::IIWA7_PROBE_URDF.as_bytes();
    fuzz("URDF", 15, valid, |b| {
        let text = String::from_utf8_lossy(b);
        sononav_kinematics::Chain::from_urdf_str(&text, "lbr_link_0", "lbr_link_ee", "probe").is_ok()
    });
}
