//! Classification metrics: confusion matrix, per-class precision / recall / F1, macro averages,
//! as a markdown table and a PNG.

use crate::Class;
use serde::Serialize;

/// `m[true][predicted]` counts.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Confusion {
    pub m: [[u64; 4]; 4],
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Scores {
    pub precision: f64,
    pub recall: f64,
    pub f1: f64,
}

impl Confusion {
    pub fn add(&mut self, truth: Class, predicted: Class) {
        self.m[truth as usize][predicted as usize] += 1;
    }
    pub fn total(&self) -> u64 {
        self.m.iter().flatten().sum()
    }
    pub fn accuracy(&self) -> f64 {
        (0..4).map(|i| self.m[i][i]).sum::<u64>() as f64 / self.total().max(1) as f64
    }
    /// Per-class scores; a class never predicted (or never present) scores 0 there.
    pub fn class(&self, k: usize) -> Scores {
        let tp = self.m[k][k] as f64;
        let predicted: u64 = (0..4).map(|i| self.m[i][k]).sum();
        let actual: u64 = self.m[k].iter().sum();
        let precision = if predicted > 0 { tp / predicted as f64 } else { 0.0 };
        let recall = if actual > 0 { tp / actual as f64 } else { 0.0 };
        let f1 = if precision + recall > 0.0 { 2.0 * precision * recall / (precision + recall) } else { 0.0 };
        Scores { precision, recall, f1 }
    }
    /// Macro averages over the four classes.
    pub fn macro_scores(&self) -> Scores {
        let s: Vec<Scores> = (0..4).map(|k| self.class(k)).collect();
        let mean = |f: fn(&Scores) -> f64| s.iter().map(f).sum::<f64>() / 4.0;
        Scores { precision: mean(|s| s.precision), recall: mean(|s| s.recall), f1: mean(|s| s.f1) }
    }

    pub fn markdown(&self) -> String {
        let mut t =
            String::from("| true \\ predicted | PSL | PSAP | TSP | background | recall |\n|---|---|---|---|---|---|\n");
        for (i, c) in Class::ALL.iter().enumerate() {
            let row: Vec<String> = self.m[i].iter().map(|v| v.to_string()).collect();
            t += &format!("| {} | {} | {:.3} |\n", c.name(), row.join(" | "), self.class(i).recall);
        }
        let p: Vec<String> = (0..4).map(|k| format!("{:.3}", self.class(k).precision)).collect();
        t += &format!("| precision | {} | |\n", p.join(" | "));
        t
    }

    /// A PNG of the row-normalised matrix: one cell of `cell` px per entry, darker = more.
    pub fn png(&self, path: &std::path::Path, cell: usize) -> std::io::Result<()> {
        let n = 4 * cell;
        let mut px = vec![255u8; n * n];
        for i in 0..4 {
            let row: u64 = self.m[i].iter().sum();
            for j in 0..4 {
                let f = if row > 0 { self.m[i][j] as f64 / row as f64 } else { 0.0 };
                let v = (255.0 * (1.0 - f)).round() as u8;
                for r in i * cell + 1..(i + 1) * cell - 1 {
                    for c in j * cell + 1..(j + 1) * cell - 1 {
                        px[r * n + c] = v;
                    }
                }
                // A tick per 10 % so the value reads without a legend.
                let ticks = (f * 10.0).round() as usize;
                for t in 0..ticks {
                    let c = j * cell + 3 + t * 3;
                    if c + 1 < (j + 1) * cell {
                        px[(i * cell + 3) * n + c] = if v > 128 { 0 } else { 255 };
                    }
                }
            }
        }
        let f = std::fs::File::create(path)?;
        let mut e = png::Encoder::new(std::io::BufWriter::new(f), n as u32, n as u32);
        e.set_color(png::ColorType::Grayscale);
        e.set_depth(png::BitDepth::Eight);
        let mut w = e.write_header().map_err(std::io::Error::other)?;
        w.write_image_data(&px).map_err(std::io::Error::other)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scores_match_a_hand_computed_matrix() {
        let mut c = Confusion::default();
        // PSL: 8 right, 2 called background; background: 1 called PSL, 9 right.
        c.m[0] = [8, 0, 0, 2];
        c.m[3] = [1, 0, 0, 9];
        let psl = c.class(0);
        assert!((psl.precision - 8.0 / 9.0).abs() < 1e-12);
        assert!((psl.recall - 0.8).abs() < 1e-12);
        assert!((psl.f1 - 2.0 * (8.0 / 9.0) * 0.8 / (8.0 / 9.0 + 0.8)).abs() < 1e-12);
        // PSAP and TSP absent and never predicted: 0 (macro over all four classes).
        assert_eq!(c.class(1).f1, 0.0);
        let bg = c.class(3);
        assert!((bg.precision - 9.0 / 11.0).abs() < 1e-12 && (bg.recall - 0.9).abs() < 1e-12);
        assert!((c.macro_scores().f1 - (psl.f1 + bg.f1) / 4.0).abs() < 1e-12);
        assert!((c.accuracy() - 17.0 / 20.0).abs() < 1e-12);
    }
}
