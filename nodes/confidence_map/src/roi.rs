//! The 8 candidate ROIs of the acoustic-shadow reward (DESIGN.md §5), in pixels of the
//! 150×150 policy image: height 80, width ∈ {80, 100, 120, 140}, top offset 10 or 20,
//! horizontally centred. ROI 0 = 80×80 at 10 (PSL); ROI 1 = 80×80 at 20 (PSAP, TSP).

/// A rectangle in image pixels (`top`/`left` inclusive, `height`/`width` in pixels).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Roi {
    pub top: usize,
    pub left: usize,
    pub height: usize,
    pub width: usize,
}

pub const ROI_COUNT: usize = 8;
const WIDTHS: [usize; 4] = [80, 100, 120, 140];
const TOPS: [usize; 2] = [10, 20];
const HEIGHT: usize = 80;

/// The candidate ROIs for an image `image_width` pixels wide, in index order
/// (width-major: (80,10), (80,20), (100,10), …).
pub fn candidate_rois(image_width: usize) -> [Roi; ROI_COUNT] {
    let mut out = [Roi { top: 0, left: 0, height: 0, width: 0 }; ROI_COUNT];
    for (k, roi) in out.iter_mut().enumerate() {
        let width = WIDTHS[k / 2];
        *roi = Roi { top: TOPS[k % 2], left: image_width.saturating_sub(width) / 2, height: HEIGHT, width };
    }
    out
}

/// Mean of `map` (row-major, `height × width`) inside `roi`, clipped to the image;
/// NaN when the clipped ROI is empty.
pub fn roi_mean(map: &[f64], height: usize, width: usize, roi: &Roi) -> f64 {
    let r1 = (roi.top + roi.height).min(height);
    let c1 = (roi.left + roi.width).min(width);
    if roi.top >= r1 || roi.left >= c1 {
        return f64::NAN;
    }
    let mut sum = 0.0;
    for r in roi.top..r1 {
        sum += map[r * width + roi.left..r * width + c1].iter().sum::<f64>();
    }
    sum / ((r1 - roi.top) * (c1 - roi.left)) as f64
}

/// Means of all 8 candidate ROIs.
pub fn roi_means(map: &[f64], height: usize, width: usize) -> [f64; ROI_COUNT] {
    candidate_rois(width).map(|roi| roi_mean(map, height, width, &roi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rois_match_the_design() {
        let r = candidate_rois(150);
        assert_eq!(r[0], Roi { top: 10, left: 35, height: 80, width: 80 });
        assert_eq!(r[1], Roi { top: 20, left: 35, height: 80, width: 80 });
        assert_eq!(r[7], Roi { top: 20, left: 5, height: 80, width: 140 });
    }

    #[test]
    fn means_of_a_ramp_are_closed_form() {
        // map[r][c] = r: the mean over rows top..top+80 is top + 39.5.
        let (h, w) = (150, 150);
        let map: Vec<f64> = (0..h * w).map(|i| (i / w) as f64).collect();
        let m = roi_means(&map, h, w);
        for (k, v) in m.iter().enumerate() {
            let top = if k % 2 == 0 { 10.0 } else { 20.0 };
            assert!((v - (top + 39.5)).abs() < 1e-12, "roi {k}: {v}");
        }
        assert!(roi_mean(&map, h, w, &Roi { top: 200, left: 0, height: 5, width: 5 }).is_nan());
    }
}
