//! Training curves as a PNG: one panel per logged quantity (loss, mean return, final distance,
//! agreement with the supervised policy) against updates, autoscaled, with a zero line where
//! zero is in range.

use std::path::Path;

const W: usize = 600;
const H: usize = 160;

/// Draws the panels of `train.csv` (columns update, …, loss, mean_return, final_mm, …).
pub fn curves(png_path: &Path, csv: &Path) -> std::io::Result<()> {
    let text = std::fs::read_to_string(csv)?;
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n);
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().unwrap_or(f64::NAN)).collect()).collect();
    let panels = ["loss", "mean_return", "final_mm", "agree"];
    let mut img = vec![255u8; W * H * panels.len() * 3];
    for (k, name) in panels.iter().enumerate() {
        let (Some(cx), Some(cy)) = (col("update"), col(name)) else { continue };
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter_map(|r| Some((*r.get(cx)?, *r.get(cy)?)))
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect();
        let top = k * H;
        // Frame.
        for x in 0..W {
            set(&mut img, x, top, [0, 0, 0]);
            set(&mut img, x, top + H - 1, [0, 0, 0]);
        }
        for y in top..top + H {
            set(&mut img, 0, y, [0, 0, 0]);
            set(&mut img, W - 1, y, [0, 0, 0]);
        }
        if pts.len() < 2 {
            continue;
        }
        let (x0, x1) = (pts[0].0, pts[pts.len() - 1].0.max(pts[0].0 + 1.0));
        let (mut y0, mut y1) = pts.iter().fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.1), a.1.max(p.1)));
        if y1 - y0 < 1e-9 {
            (y0, y1) = (y0 - 1.0, y1 + 1.0);
        }
        let px = |x: f64| (5.0 + (x - x0) / (x1 - x0) * (W - 11) as f64) as i64;
        let py = |y: f64| (top as f64 + 5.0 + (y1 - y) / (y1 - y0) * (H - 11) as f64) as i64;
        if y0 < 0.0 && y1 > 0.0 {
            let z = py(0.0) as usize;
            for x in (1..W - 1).step_by(3) {
                set(&mut img, x, z, [160, 160, 160]);
            }
        }
        let colour = [[200, 30, 30], [30, 120, 30], [30, 30, 200], [150, 90, 0]][k % 4];
        for w in pts.windows(2) {
            let (a, b) = ((px(w[0].0), py(w[0].1)), (px(w[1].0), py(w[1].1)));
            let n = (b.0 - a.0).abs().max((b.1 - a.1).abs()).max(1);
            for t in 0..=n {
                let x = a.0 + (b.0 - a.0) * t / n;
                let y = a.1 + (b.1 - a.1) * t / n;
                set(&mut img, x as usize, y as usize, colour);
            }
        }
    }
    let f = std::fs::File::create(png_path)?;
    let mut e = png::Encoder::new(std::io::BufWriter::new(f), W as u32, (H * panels.len()) as u32);
    e.set_color(png::ColorType::Rgb);
    e.set_depth(png::BitDepth::Eight);
    let mut w = e.write_header().map_err(std::io::Error::other)?;
    w.write_image_data(&img).map_err(std::io::Error::other)
}

fn set(img: &mut [u8], x: usize, y: usize, c: [u8; 3]) {
    let i = 3 * (y * W + x);
    if x < W && i + 2 < img.len() {
        img[i..i + 3].copy_from_slice(&c);
    }
}
