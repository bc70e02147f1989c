//! The rl_policy node's logic, without DDS: mono8 150×150 images in, the 4-frame stack at
//! the policy's input size, `/nav/q_values` out (10 Q-values, the chosen action, the stamp of
//! the image they answer). `main.rs` wires it to the runtime; tests wire it to channels.

use sononav_msgs::sensor_msgs::{Image, ImageError};
use sononav_msgs::sononav_msgs::NavigationQ;
use std::collections::VecDeque;

#[derive(Debug, thiserror::Error)]
pub enum DropReason {
    #[error("encoding {0:?} is not supported (mono8/8UC1 expected)")]
    Encoding(String),
    #[error("image is {w}×{h}, the policy expects 150×150 (/us/image after us_image)")]
    Size { w: u32, h: u32 },
    #[error("image stamped {0} ns is older than the last one; dropped to keep the stack in order")]
    OutOfOrder(i64),
    #[error(transparent)]
    Image(#[from] ImageError),
}

/// The frame stack and the policy behind a closure (observation → Q-values).
pub struct PolicyNode<F: FnMut(&[u8]) -> Vec<f32>> {
    size: usize,
    frames: VecDeque<Vec<u8>>,
    last_stamp: Option<i64>,
    q: F,
}

impl<F: FnMut(&[u8]) -> Vec<f32>> PolicyNode<F> {
    /// `size`: the policy's input (150 or a divisor of it).
    pub fn new(size: usize, q: F) -> Self {
        assert!(size > 0 && 150 % size == 0, "policy input must divide 150");
        PolicyNode { size, frames: VecDeque::new(), last_stamp: None, q }
    }

    /// Starts a new stack (e.g. a new episode or after a reposition).
    pub fn clear(&mut self) {
        self.frames.clear();
        self.last_stamp = None;
    }

    pub fn process(&mut self, img: &Image) -> Result<NavigationQ, DropReason> {
        if !matches!(img.encoding.as_str(), "mono8" | "8UC1") {
            return Err(DropReason::Encoding(img.encoding.clone()));
        }
        img.validate()?;
        if img.width != 150 || img.height != 150 {
            return Err(DropReason::Size { w: img.width, h: img.height });
        }
        let stamp = img.header.stamp.to_nanos();
        if self.last_stamp.is_some_and(|s| stamp < s) {
            return Err(DropReason::OutOfOrder(stamp));
        }
        self.last_stamp = Some(stamp);
        let f = crate::env::box_downsample(&img.data, 150, img.step as usize, self.size);
        if self.frames.is_empty() {
            // The first image fills the stack, as at an episode start.
            self.frames.extend(std::iter::repeat_n(f.clone(), crate::env::FRAMES - 1));
        } else if self.frames.len() == crate::env::FRAMES {
            self.frames.pop_front();
        }
        self.frames.push_back(f);
        let obs: Vec<u8> = self.frames.iter().flatten().copied().collect();
        let q = (self.q)(&obs);
        let mut q_values = [0f32; 10];
        q_values.copy_from_slice(&q[..10]);
        let action = (0..10).max_by(|&a, &b| q_values[a].total_cmp(&q_values[b])).expect("10 actions") as u8;
        Ok(NavigationQ { header: img.header.clone(), q_values, action })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sononav_msgs::builtin_interfaces::Time;
    use sononav_msgs::std_msgs::Header;

    fn img(ns: i64, v: u8) -> Image {
        Image::mono8(Header { stamp: Time::from_nanos(ns), frame_id: "probe".into() }, 150, 150, vec![v; 150 * 150])
    }

    #[test]
    fn the_stack_holds_the_last_four_frames_and_answers_with_the_image_stamp() {
        let mut seen: Vec<Vec<u8>> = vec![];
        let mut node = PolicyNode::new(75, |obs: &[u8]| {
            seen.push((0..4).map(|k| obs[k * 75 * 75]).collect());
            // Q = frame means: action 3 (the newest frame) wins.
            (0..10).map(|a| if a < 4 { obs[a * 75 * 75] as f32 } else { -1.0 }).collect()
        });
        let out: Vec<NavigationQ> = [(1, 10), (2, 20), (3, 30), (4, 40), (5, 50)]
            .iter()
            .map(|&(t, v)| node.process(&img(t, v)).unwrap())
            .collect();
        assert_eq!(out[4].header.stamp.to_nanos(), 5);
        assert_eq!(out[4].action, 3);
        drop(node);
        assert_eq!(seen[0], [10, 10, 10, 10]);
        assert_eq!(seen[1], [10, 10, 10, 20]);
        assert_eq!(seen[4], [20, 30, 40, 50]);
    }

    #[test]
    fn bad_images_are_dropped_with_a_reason() {
        let mut node = PolicyNode::new(75, |_: &[u8]| vec![0.0; 10]);
        node.process(&img(10, 1)).unwrap();
        assert!(matches!(node.process(&img(5, 1)), Err(DropReason::OutOfOrder(5))));
        let mut rgb = img(11, 1);
        rgb.encoding = "rgb8".into();
        assert!(node.process(&rgb).unwrap_err().to_string().contains("rgb8"));
        let small = Image::mono8(Header::default(), 100, 100, vec![0; 100 * 100]);
        assert!(node.process(&small).unwrap_err().to_string().contains("100×100"));
        let mut short = img(12, 1);
        short.data.truncate(10);
        assert!(matches!(node.process(&short), Err(DropReason::Image(_))));
        let f = Image::float32(Header::default(), 150, 150, &vec![f32::NAN; 150 * 150]);
        assert!(node.process(&f).unwrap_err().to_string().contains("32FC1"));
    }
}
