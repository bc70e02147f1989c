//! The rl_policy node's logic, without DDS: mono8 150×150 images in, the 4-frame stack at
//! the policy's input size, `/nav/q_values` out (10 Q-values, the chosen action, the stamp of
//! the image they answer). The stack advances on the coordinator's decision images, named by
//! stamp in its step status. `main.rs` wires it to the runtime; tests call it directly.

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
    #[error("the policy reads the probe's heading, and no probe pose has come yet (/probe/pose)")]
    NoPose,
}

/// How many recent frames wait to be committed by stamp.
const RECENT: usize = 32;

/// The policy's frame stack. The observation of an image is the last `FRAMES − 1` committed
/// frames (the decision images of the previous steps, as the environment stacks them) and
/// the image itself; a short history is padded with its oldest frame, as at an episode start.
/// Frames are committed by the coordinator's step status ([`PolicyNode::commit`]) or, with
/// `auto_commit`, every image is (a policy run on a plain image stream).
pub struct PolicyNode {
    size: usize,
    history: VecDeque<Vec<u8>>,
    /// Recent images: stamp, frame and the action this node answered it with.
    recent: VecDeque<(i64, Vec<u8>, u8)>,
    last_stamp: Option<i64>,
    auto_commit: bool,
    /// Append this many previous actions (those of the last committed frames, most recent
    /// first) to each observation.
    prev_actions: usize,
    prevs: VecDeque<u8>,
    /// For a `heading` policy: the patient's heading in the base frame (rad); each frame
    /// carries the heading byte of the latest probe pose.
    heading: Option<f64>,
    pose: Option<scan_model::Pose>,
}

impl PolicyNode {
    /// `size`: the policy's input (150 or a divisor of it).
    pub fn new(size: usize, auto_commit: bool) -> Self {
        assert!(size > 0 && 150 % size == 0, "policy input must divide 150");
        PolicyNode {
            size,
            history: VecDeque::new(),
            recent: VecDeque::new(),
            last_stamp: None,
            auto_commit,
            prev_actions: 0,
            prevs: VecDeque::new(),
            heading: None,
            pose: None,
        }
    }

    /// Frames carry the probe's heading byte (`env::heading_byte`), as a `heading` policy
    /// reads them, with the patient's heading `offset_rad` in the base frame taken off.
    pub fn with_heading(mut self, offset_rad: f64) -> Self {
        self.heading = Some(offset_rad);
        self
    }

    /// The latest probe pose (`world_from_probe`), for the heading of the next images.
    pub fn set_pose(&mut self, pose: scan_model::Pose) {
        self.pose = Some(pose);
    }

    /// Observations end with `k` previous actions' bytes, as a `prev_action` policy reads
    /// them: the actions answered for the last committed frames, most recent first
    /// (`env::NO_ACTION` where there were none since a new goal). 0 = none.
    pub fn with_prev_actions(mut self, k: usize) -> Self {
        assert!(k <= crate::env::MAX_PREV_ACTIONS, "at most {} previous actions", crate::env::MAX_PREV_ACTIONS);
        self.prev_actions = k;
        self
    }

    /// Starts a new stack (a new goal).
    pub fn clear(&mut self) {
        self.history.clear();
        self.prevs.clear();
    }

    fn push_prev(&mut self, a: u8) {
        self.prevs.push_front(a);
        self.prevs.truncate(crate::env::MAX_PREV_ACTIONS);
    }

    /// Makes the frame of the image stamped `stamp` part of the stack; false if it is not one
    /// of the recent images.
    pub fn commit(&mut self, stamp: i64) -> bool {
        let Some(i) = self.recent.iter().position(|(s, _, _)| *s == stamp) else { return false };
        let f = self.recent[i].1.clone();
        self.push_prev(self.recent[i].2);
        self.push_history(f);
        true
    }

    fn push_history(&mut self, f: Vec<u8>) {
        if self.history.len() == crate::env::FRAMES - 1 {
            self.history.pop_front();
        }
        self.history.push_back(f);
    }

    /// The Q-values of the image with the policy `q` (observation → 10 Q-values).
    pub fn process(&mut self, img: &Image, q: &mut dyn FnMut(&[u8]) -> Vec<f32>) -> Result<NavigationQ, DropReason> {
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
        let heading = match (self.heading, &self.pose) {
            (None, _) => None,
            (Some(off), Some(p)) => Some(crate::env::heading_byte(p, off)),
            (Some(_), None) => return Err(DropReason::NoPose),
        };
        self.last_stamp = Some(stamp);
        let mut f = crate::env::box_downsample(&img.data, 150, img.step as usize, self.size);
        f.extend(heading);
        let pad = self.history.front().unwrap_or(&f);
        let mut obs = Vec::with_capacity(crate::env::FRAMES * f.len());
        for _ in self.history.len()..crate::env::FRAMES - 1 {
            obs.extend_from_slice(pad);
        }
        self.history.iter().for_each(|h| obs.extend_from_slice(h));
        obs.extend_from_slice(&f);
        obs.extend((0..self.prev_actions).map(|j| self.prevs.get(j).copied().unwrap_or(crate::env::NO_ACTION)));
        let qv = q(&obs);
        let mut q_values = [0f32; 10];
        q_values.copy_from_slice(&qv[..10]);
        let action = (0..10).max_by(|&a, &b| q_values[a].total_cmp(&q_values[b])).expect("10 actions") as u8;
        if self.auto_commit {
            self.push_history(f);
            self.push_prev(action);
        } else {
            if self.recent.len() == RECENT {
                self.recent.pop_front();
            }
            self.recent.push_back((stamp, f, action));
        }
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
        let mut node = PolicyNode::new(75, true);
        let mut q = |obs: &[u8]| {
            seen.push((0..4).map(|k| obs[k * 75 * 75]).collect());
            // Q = frame means: action 3 (the newest frame) wins.
            (0..10).map(|a| if a < 4 { obs[a * 75 * 75] as f32 } else { -1.0 }).collect()
        };
        let out: Vec<NavigationQ> = [(1, 10), (2, 20), (3, 30), (4, 40), (5, 50)]
            .iter()
            .map(|&(t, v)| node.process(&img(t, v), &mut q).unwrap())
            .collect();
        assert_eq!(out[4].header.stamp.to_nanos(), 5);
        assert_eq!(out[4].action, 3);
        assert_eq!(seen[0], [10, 10, 10, 10]);
        assert_eq!(seen[1], [10, 10, 10, 20]);
        assert_eq!(seen[4], [20, 30, 40, 50]);
    }

    #[test]
    fn only_committed_decision_frames_enter_the_stack() {
        let mut seen: Vec<Vec<u8>> = vec![];
        let mut node = PolicyNode::new(75, false);
        let mut q = |obs: &[u8]| {
            seen.push((0..4).map(|k| obs[k * 75 * 75]).collect());
            vec![0.0; 10]
        };
        // Decision images 10 and 40 are committed; 20 and 30 (the probe moving) are not.
        for (t, v) in [(1, 10), (2, 20), (3, 30), (4, 40)] {
            node.process(&img(t, v), &mut q).unwrap();
            if t == 1 || t == 4 {
                assert!(node.commit(t));
            }
        }
        node.process(&img(5, 50), &mut q).unwrap();
        assert!(!node.commit(99), "an unknown stamp commits nothing");
        node.clear();
        node.process(&img(6, 60), &mut q).unwrap();
        assert_eq!(seen[0], [10, 10, 10, 10]);
        assert_eq!(seen[1], [10, 10, 10, 20]);
        assert_eq!(seen[2], [10, 10, 10, 30]);
        assert_eq!(seen[4], [10, 10, 40, 50]);
        assert_eq!(seen[5], [60, 60, 60, 60], "a new goal starts a new stack");
    }

    #[test]
    fn the_previous_action_is_that_of_the_last_committed_frame() {
        let mut tails = vec![];
        let mut node = PolicyNode::new(75, false).with_prev_actions(1);
        // Q-values that pick action (first pixel / 10) % 10.
        let mut q = |obs: &[u8]| {
            assert_eq!(obs.len(), 4 * 75 * 75 + 1);
            tails.push(obs[4 * 75 * 75]);
            let a = (obs[3 * 75 * 75] / 10 % 10) as usize;
            (0..10).map(|k| if k == a { 1.0 } else { 0.0 }).collect::<Vec<f32>>()
        };
        for (t, v) in [(1, 30), (2, 70), (3, 50)] {
            let out = node.process(&img(t, v), &mut q).unwrap();
            assert_eq!(out.action, v / 10);
            if t != 2 {
                assert!(node.commit(t));
            }
        }
        node.process(&img(4, 90), &mut q).unwrap();
        node.clear();
        node.process(&img(5, 20), &mut q).unwrap();
        // None at the start, 3 after frame 1 (7 was never committed), 5 after frame 3, none again
        // after a new goal.
        assert_eq!(tails, [NO, 3, 3, 5, NO]);
        // Without the option the observation is the frames alone.
        let mut plain = PolicyNode::new(75, true);
        plain
            .process(&img(1, 1), &mut |o: &[u8]| {
                assert_eq!(o.len(), 4 * 75 * 75);
                vec![0.0; 10]
            })
            .unwrap();
    }

    const NO: u8 = crate::env::NO_ACTION;

    #[test]
    fn three_previous_actions_are_those_of_the_last_three_committed_frames() {
        let mut tails: Vec<Vec<u8>> = vec![];
        let mut node = PolicyNode::new(75, false).with_prev_actions(3);
        let n = 4 * 75 * 75;
        let mut q = |obs: &[u8]| {
            assert_eq!(obs.len(), n + 3);
            tails.push(obs[n..].to_vec());
            let a = (obs[3 * 75 * 75] / 10 % 10) as usize;
            (0..10).map(|k| if k == a { 1.0 } else { 0.0 }).collect::<Vec<f32>>()
        };
        for (t, v) in [(1, 30), (2, 70), (3, 50), (4, 10), (5, 80)] {
            node.process(&img(t, v), &mut q).unwrap();
            if t != 2 {
                assert!(node.commit(t));
            }
        }
        node.clear();
        node.process(&img(6, 20), &mut q).unwrap();
        assert_eq!(
            tails,
            [vec![NO, NO, NO], vec![3, NO, NO], vec![3, NO, NO], vec![5, 3, NO], vec![1, 5, 3], vec![NO, NO, NO]]
        );
    }

    #[test]
    fn heading_frames_carry_the_heading_of_the_latest_pose() {
        let turned = |deg: f64| {
            let (s, c) = deg.to_radians().sin_cos();
            scan_model::Pose {
                rotation: scan_model::geom::Mat3([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]),
                translation: [0.1, 0.2, 0.3],
            }
        };
        let mut node = PolicyNode::new(75, true).with_heading(0.0).with_prev_actions(1);
        let fl = 75 * 75 + 1;
        let mut seen = vec![];
        let mut q = |obs: &[u8]| {
            assert_eq!(obs.len(), 4 * fl + 1);
            seen.push(((0..4).map(|k| obs[k * fl + fl - 1]).collect::<Vec<u8>>(), obs[3 * fl]));
            vec![0.0; 10]
        };
        assert!(matches!(node.process(&img(1, 10), &mut q), Err(DropReason::NoPose)));
        node.set_pose(turned(90.0));
        node.process(&img(2, 20), &mut q).unwrap();
        node.set_pose(turned(180.0));
        node.process(&img(3, 30), &mut q).unwrap();
        // The image bytes are unchanged; the heading byte follows each frame's pose.
        assert_eq!(seen, [(vec![64, 64, 64, 64], 20), (vec![64, 64, 64, 128], 30)]);
        let mut off = PolicyNode::new(75, true).with_heading(90f64.to_radians());
        off.set_pose(turned(90.0));
        off.process(&img(1, 1), &mut |o: &[u8]| {
            assert_eq!(o[4 * fl - 1], 0, "the patient's heading is taken off");
            vec![0.0; 10]
        })
        .unwrap();
    }

    #[test]
    fn bad_images_are_dropped_with_a_reason() {
        let mut node = PolicyNode::new(75, true);
        let mut q = |_: &[u8]| vec![0.0; 10];
        node.process(&img(10, 1), &mut q).unwrap();
        assert!(matches!(node.process(&img(5, 1), &mut q), Err(DropReason::OutOfOrder(5))));
        let mut rgb = img(11, 1);
        rgb.encoding = "rgb8".into();
        assert!(node.process(&rgb, &mut q).unwrap_err().to_string().contains("rgb8"));
        let small = Image::mono8(Header::default(), 100, 100, vec![0; 100 * 100]);
        assert!(node.process(&small, &mut q).unwrap_err().to_string().contains("100×100"));
        let mut short = img(12, 1);
        short.data.truncate(10);
        assert!(matches!(node.process(&short, &mut q), Err(DropReason::Image(_))));
        let f = Image::float32(Header::default(), 150, 150, &vec![f32::NAN; 150 * 150]);
        assert!(node.process(&f, &mut q).unwrap_err().to_string().contains("32FC1"));
    }
}
