//! The OpenIGTLink reader against messages encoded here by the public protocol (header,
//! CRC-64, IMAGE bodies for header versions 1 and 2), malformed messages, and a TCP server
//! written in the test that drops its client.

use std::io::Write;
use std::net::TcpListener;
use std::time::{Duration, Instant};
use us_image::client::{Backoff, Client};
use us_image::igtl::{Header, IgtlError, Image, Message, Scalar, crc64, decode, encode_image, read_message};
use us_image::process::{Crop, Frame, Params, ProcessError, process};

fn image(w: u16, h: u16, scalar: Scalar, big_endian: bool, spacing: f32, f: impl Fn(usize, usize) -> f64) -> Image {
    let mut data = vec![];
    for y in 0..h as usize {
        for x in 0..w as usize {
            let v = f(x, y);
            let b: Vec<u8> = match scalar {
                Scalar::I8 => (v as i8).to_be_bytes().to_vec(),
                Scalar::U8 => (v as u8).to_be_bytes().to_vec(),
                Scalar::I16 => (v as i16).to_be_bytes().to_vec(),
                Scalar::U16 => (v as u16).to_be_bytes().to_vec(),
                Scalar::I32 => (v as i32).to_be_bytes().to_vec(),
                Scalar::U32 => (v as u32).to_be_bytes().to_vec(),
                Scalar::F32 => (v as f32).to_be_bytes().to_vec(),
                Scalar::F64 => v.to_be_bytes().to_vec(),
            };
            if big_endian { data.extend(b) } else { data.extend(b.iter().rev()) }
        }
    }
    Image {
        components: 1,
        scalar,
        big_endian,
        ras: true,
        size: [w, h, 1],
        matrix: [spacing, 0.0, 0.0, 0.0, spacing, 0.0, 0.0, 0.0, 1.0, 10.0, -20.0, 30.0],
        sub_offset: [0, 0, 0],
        sub_size: [w, h, 1],
        data,
        metadata: vec![],
    }
}

/// A header with a valid CRC for `body` (to reach the body checks).
fn header_for(version: u16, kind: &str, body: &[u8]) -> Header {
    Header {
        version,
        kind: kind.into(),
        device: "d".into(),
        timestamp: 0,
        body_size: body.len() as u64,
        crc: crc64(body),
    }
}

fn parse(bytes: &[u8]) -> Result<Message, IgtlError> {
    read_message(&mut std::io::Cursor::new(bytes))
}

#[test]
fn crc64_is_ecma_182() {
    // The CRC-64/ECMA-182 check value.
    assert_eq!(crc64(b"123456789"), 0x6C40_DF5F_0B49_7347);
    assert_eq!(crc64(b""), 0);
}

#[test]
fn images_round_trip_in_both_header_versions_and_byte_orders() {
    let mut meta = image(40, 30, Scalar::U16, false, 0.2, |x, y| (x * 1000 + y) as f64);
    meta.metadata = vec![("Probe".into(), "C5-2".into()), ("DepthMm".into(), "80".into())];
    for (img, version) in [
        (image(40, 30, Scalar::U8, true, 0.3, |x, y| ((x + 3 * y) % 256) as f64), 1),
        (meta, 2),
        (image(8, 6, Scalar::F32, true, 0.5, |x, y| x as f64 * 0.25 - y as f64), 2),
        (image(8, 6, Scalar::I16, false, 0.5, |x, y| x as f64 * 100.0 - y as f64 * 1000.0), 1),
        (image(5, 4, Scalar::F64, false, 0.5, |x, y| x as f64 / 3.0 - y as f64), 2),
    ] {
        let ts = Header::timestamp_from_ns(1_700_000_000_250_000_000);
        let bytes = encode_image(&img, version, "Image_Reference", ts);
        assert_eq!(&bytes[2..7], b"IMAGE");
        let Message::Image(h, back) = parse(&bytes).unwrap() else { panic!("not an image") };
        assert_eq!((h.version, h.device.as_str()), (version, "Image_Reference"));
        assert!((h.stamp_ns() as i64 - 1_700_000_000_250_000_000).abs() <= 1);
        assert_eq!(back, img);
        let s = back.spacing();
        assert!((s[0] - img.matrix[0] as f64).abs() < 1e-6 && (s[2] - 1.0).abs() < 1e-6);
    }
    // Values decode in either byte order.
    let le = image(3, 2, Scalar::U16, false, 1.0, |x, y| (x * 300 + y) as f64);
    assert_eq!(le.value(2), 600.0);
    assert_eq!(le.value(3), 1.0);
    let i16le = image(3, 2, Scalar::I16, false, 1.0, |x, y| x as f64 * 10.0 - y as f64 * 1000.0);
    assert_eq!((i16le.value(1), i16le.value(3)), (10.0, -1000.0));
}

#[test]
fn malformed_messages_give_clear_errors() {
    let good = encode_image(&image(4, 4, Scalar::U8, true, 0.5, |x, _| x as f64), 1, "dev", 0);
    // Truncated header and body.
    assert!(matches!(parse(&good[..30]), Err(IgtlError::Truncated { what: "header", .. })));
    assert!(matches!(parse(&good[..good.len() - 3]), Err(IgtlError::Truncated { what: "body", .. })));
    assert!(matches!(parse(&[]), Err(IgtlError::Closed)));
    // One flipped body byte: CRC mismatch.
    let mut b = good.clone();
    *b.last_mut().unwrap() ^= 1;
    assert!(matches!(parse(&b), Err(IgtlError::Crc { .. })));
    // Unknown header version; absurd body size.
    let mut b = good.clone();
    b[1] = 7;
    assert!(matches!(parse(&b), Err(IgtlError::Version(7))));
    let mut b = good.clone();
    b[42..50].copy_from_slice(&u64::MAX.to_be_bytes());
    assert!(matches!(parse(&b), Err(IgtlError::TooLarge(_))));
    // Body fields: re-encode with a valid CRC so the body check is reached.
    let reframe = |mut body: Vec<u8>, edit: &dyn Fn(&mut Vec<u8>)| {
        edit(&mut body);
        decode(header_for(1, "IMAGE", &body), body)
    };
    let body = good[58..].to_vec();
    for (edit, want) in [
        (&(|b: &mut Vec<u8>| b[3] = 9) as &dyn Fn(&mut Vec<u8>), "scalar type 9"),
        (&|b: &mut Vec<u8>| b[4] = 0, "endian"),
        (&|b: &mut Vec<u8>| b[5] = 5, "coordinate"),
        (&|b: &mut Vec<u8>| b.truncate(b.len() - 1), "pixel bytes"),
        (&|b: &mut Vec<u8>| b.truncate(50), "72-byte image header"),
        (&|b: &mut Vec<u8>| b[66..68].copy_from_slice(&9u16.to_be_bytes()), "outside"),
        (&|b: &mut Vec<u8>| b[12..16].copy_from_slice(&f32::NAN.to_bits().to_be_bytes()), "non-finite"),
    ] {
        let e = reframe(body.clone(), edit).unwrap_err();
        assert!(e.to_string().contains(want), "{e} (wanted {want})");
    }
    // Version 2: metadata sizes that do not fit.
    let mut m = image(4, 4, Scalar::U8, true, 0.5, |_, _| 1.0);
    m.metadata = vec![("k".into(), "v".into())];
    let v2 = encode_image(&m, 2, "d", 0);
    let mut body = v2[58..].to_vec();
    body[4..8].copy_from_slice(&1000u32.to_be_bytes());
    assert!(decode(header_for(2, "IMAGE", &body), body).unwrap_err().to_string().contains("does not fit"));
}

#[test]
fn the_client_skips_other_messages_survives_bad_ones_and_reconnects() {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let frames: Vec<Vec<u8>> = (0..3u8)
        .map(|k| {
            encode_image(
                &image(16, 8, Scalar::U8, true, 0.5, move |x, _| (x as u8 + k) as f64),
                1 + (k % 2) as u16,
                "us",
                k as u64,
            )
        })
        .collect();
    let server = {
        let frames = frames.clone();
        std::thread::spawn(move || {
            // First connection: image 0, a STATUS message, a corrupted image, image 1, then a
            // message cut in half and the connection dropped.
            let (mut s, _) = listener.accept().unwrap();
            s.write_all(&frames[0]).unwrap();
            let body = vec![0u8; 30];
            s.write_all(&header_for(1, "STATUS", &body).encode()).unwrap();
            s.write_all(&body).unwrap();
            let mut bad = frames[2].clone();
            *bad.last_mut().unwrap() ^= 0xff;
            s.write_all(&bad).unwrap();
            s.write_all(&frames[1]).unwrap();
            s.write_all(&frames[2][..40]).unwrap();
            drop(s);
            // Second connection: image 2.
            let (mut s, _) = listener.accept().unwrap();
            s.write_all(&frames[2]).unwrap();
            std::thread::sleep(Duration::from_millis(300));
        })
    };
    let mut c = Client::new(&addr);
    c.backoff = Backoff::new(Duration::from_millis(50), Duration::from_millis(400));
    let (h, img) = c.next_image().unwrap();
    assert_eq!((h.timestamp, img.value(0)), (0, 0.0));
    assert!(matches!(c.next_image(), Err(IgtlError::Crc { .. })), "the corrupted image");
    assert!(c.connected(), "a bad message keeps the connection");
    let (h, img) = c.next_image().unwrap();
    assert_eq!((h.timestamp, h.version, img.value(0)), (1, 2, 1.0));
    assert!(matches!(c.next_image(), Err(IgtlError::Truncated { .. })));
    assert!(!c.connected());
    let t = Instant::now();
    let (h, img) = c.next_image().unwrap();
    assert_eq!((h.timestamp, img.value(0)), (2, 2.0));
    assert!(t.elapsed() >= Duration::from_millis(45), "waited out the backoff");
    server.join().unwrap();
    // The server is gone: connection refused, the backoff grows to its cap.
    drop(c);
    let mut c = Client::new(&addr);
    c.backoff = Backoff::new(Duration::from_millis(10), Duration::from_millis(40));
    for _ in 0..4 {
        assert!(matches!(c.next_image(), Err(IgtlError::Io(_))));
    }
    let mut b = Backoff::new(Duration::from_millis(10), Duration::from_millis(40));
    assert_eq!([b.fail(), b.fail(), b.fail(), b.fail()].map(|d| d.as_millis()), [10, 20, 40, 40]);
}

#[test]
fn frames_become_the_policys_image() {
    // At 0.5 mm already and 150 × 150: unchanged.
    let img = image(150, 150, Scalar::U8, true, 0.5, |x, y| ((x * 7 + y * 3) % 256) as f64);
    let f = Frame::from_igtl(&img);
    let out = process(&f, &Params::default()).unwrap();
    assert_eq!(out, img.data);
    // 300 × 300 at 0.25 mm with a horizontal ramp: each output pixel averages two source
    // columns, v = 2c + 0.5 rounded (bilinear between centres).
    let img = image(300, 300, Scalar::U8, true, 0.25, |x, _| (x % 256) as f64 * 0.5);
    let out = process(&Frame::from_igtl(&img), &Params::default()).unwrap();
    for c in [0usize, 10, 100, 149] {
        let src = [(2 * c) as f64, (2 * c + 1) as f64].map(|x| ((x as usize % 256) as f64 * 0.5).floor());
        let want = (0.5 * (src[0] + src[1])).round() as u8;
        assert!((out[75 * 150 + c] as i32 - want as i32).abs() <= 1, "column {c}: {} vs {want}", out[75 * 150 + c]);
    }
    // uint16 maps its range to mono8; a pixel crop keeps the top edge and centres the rest.
    let img = image(200, 160, Scalar::U16, false, 0.5, |x, y| if x >= 100 { 65535.0 } else { y as f64 * 257.0 });
    let p = Params { crop: Some(Crop::Pixels([10, 25, 140, 150])), ..Default::default() };
    let out = process(&Frame::from_igtl(&img), &p).unwrap();
    assert_eq!(out[0], 10, "row 0 of the output is row 10 of the source");
    assert_eq!(out[149], 255, "the right side of the crop");
    assert_eq!(out[145 * 150], 0, "below the 140-row crop: outside");
    // The same crop in mm.
    let p_mm = Params { crop: Some(Crop::Mm([5.0, 12.5, 70.0, 75.0])), ..Default::default() };
    assert_eq!(process(&Frame::from_igtl(&img), &p_mm).unwrap(), out);
    // Bad crops, spacing and sizes are errors.
    let f = Frame::from_igtl(&img);
    assert!(matches!(
        process(&f, &Params { crop: Some(Crop::Pixels([0, 0, 200, 10])), ..Default::default() }),
        Err(ProcessError::Crop(..))
    ));
    let mut g = f.clone();
    g.spacing = [0.0, 0.5];
    assert!(matches!(process(&g, &Params::default()), Err(ProcessError::Spacing(_))));
    assert!(matches!(Frame::from_mono8(&[0; 10], 4, 4, [0.5, 0.5]), Err(ProcessError::Size(..))));
}
