//! Where episodes end, as a picture: per view a panel of the final offsets in the anatomy's
//! frame (lateral across, along the spine up, mm), one method's ends in grey and another's in
//! red, a 5 mm circle round the goal and a grid every 10 mm (±45 mm; ends beyond sit on the
//! border). Reads `sononav evaluate`'s cases.csv files (columns method, view, lateral_mm,
//! along_mm).
//!
//! `cargo run --release -p rl_policy --example ends_plot -- OUT.png METHOD_A METHOD_B CASES.csv…`
use std::collections::HashMap;

const S: usize = 300;
const RANGE_MM: f64 = 45.0;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [out, a, b, files @ ..] = args.as_slice() else {
        return Err("usage: ends_plot OUT.png METHOD_A METHOD_B CASES.csv…".into());
    };
    // (method, view) → ends (lateral, along).
    let mut ends: HashMap<(String, String), Vec<(f64, f64)>> = HashMap::new();
    for f in files {
        let text = std::fs::read_to_string(f).map_err(|e| format!("{f}: {e}"))?;
        let mut lines = text.lines();
        let head: Vec<&str> = lines.next().ok_or(format!("{f}: empty"))?.split(',').collect();
        let col = |name: &str| head.iter().position(|h| *h == name).ok_or(format!("{f}: no column {name}"));
        let (m, v, lat, al) = (col("method")?, col("view")?, col("lateral_mm")?, col("along_mm")?);
        for (i, line) in lines.enumerate() {
            let c: Vec<&str> = line.split(',').collect();
            let num = |k: usize| c.get(k).and_then(|s| s.parse::<f64>().ok()).ok_or(format!("{f}: line {}", i + 2));
            let key = (c.get(m).unwrap_or(&"").to_string(), c.get(v).unwrap_or(&"").to_string());
            ends.entry(key).or_default().push((num(lat)?, num(al)?));
        }
    }
    let views = ["PSL", "PSAP", "TSP"];
    let w = S * views.len();
    let mut img = vec![255u8; 3 * w * S];
    let mut set = |x: i64, y: i64, c: [u8; 3]| {
        if (0..w as i64).contains(&x) && (0..S as i64).contains(&y) {
            let i = 3 * (y as usize * w + x as usize);
            img[i..i + 3].copy_from_slice(&c);
        }
    };
    let scale = (S as f64 / 2.0 - 6.0) / RANGE_MM;
    for (k, view) in views.iter().enumerate() {
        let (cx, cy) = ((k * S + S / 2) as f64, (S / 2) as f64);
        let px = |lat: f64, al: f64| {
            let (l, a) = (lat.clamp(-RANGE_MM, RANGE_MM), al.clamp(-RANGE_MM, RANGE_MM));
            ((cx + l * scale).round() as i64, (cy - a * scale).round() as i64)
        };
        for g in (-40..=40).step_by(10) {
            let c = if g == 0 { [150, 150, 150] } else { [225, 225, 225] };
            for t in -(RANGE_MM as i64)..=(RANGE_MM as i64) {
                let t = t as f64;
                let (x, y) = px(g as f64, t);
                set(x, y, c);
                let (x, y) = px(t, g as f64);
                set(x, y, c);
            }
        }
        for d in 0..360 {
            let r = (d as f64).to_radians();
            let (x, y) = px(5.0 * r.cos(), 5.0 * r.sin());
            set(x, y, [30, 140, 30]);
        }
        // Panel borders.
        for t in 0..S as i64 {
            for (x, y) in [((k * S) as i64, t), (t + (k * S) as i64, 0), (t + (k * S) as i64, S as i64 - 1)] {
                set(x, y, [0, 0, 0]);
            }
        }
        for (method, colour) in [(a, [120, 120, 120]), (b, [210, 30, 30])] {
            let pts = ends.get(&(method.clone(), view.to_string())).map_or(&[][..], |v| v.as_slice());
            for &(lat, al) in pts {
                let (x, y) = px(lat, al);
                for (dx, dy) in [(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)] {
                    set(x + dx, y + dy, colour);
                }
            }
            println!("{view} {method}: {} ends", pts.len());
        }
    }
    let f = std::fs::File::create(out).map_err(|e| format!("{out}: {e}"))?;
    let mut e = png::Encoder::new(std::io::BufWriter::new(f), w as u32, S as u32);
    e.set_color(png::ColorType::Rgb);
    e.set_depth(png::BitDepth::Eight);
    e.write_header()?.write_image_data(&img)?;
    Ok(())
}
