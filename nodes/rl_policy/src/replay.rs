//! Experience replay that stores each frame once: an observation is 4 frame indices, the next
//! observation drops the oldest and adds the step's new frame. FIFO; sampling is uniform.

use crate::env::MAX_PREV_ACTIONS;
use sim_probe::noise::Rng;

/// The actions before an observation, most recent first (None before the episode's start).
pub type Prevs = [Option<usize>; MAX_PREV_ACTIONS];

#[derive(Debug, Clone, Copy)]
struct Transition {
    /// Frame ids of s (oldest first) and the new frame of s'.
    frames: [u64; 5],
    /// The actions before s, most recent first (255 = none, before the episode's start).
    prevs: [u8; MAX_PREV_ACTIONS],
    action: u8,
    /// The supervised policy's action in s (for the large-margin term).
    expert: u8,
    reward: f32,
    done: bool,
}

pub struct Replay {
    frame_len: usize,
    /// Ring of frames by id (id % frame_cap).
    frames: Vec<u8>,
    frame_cap: usize,
    next_frame: u64,
    items: Vec<Transition>,
    cap: usize,
    next: usize,
}

impl Replay {
    /// `capacity` transitions of frames with `frame_len` bytes.
    pub fn new(capacity: usize, frame_len: usize) -> Replay {
        // Each transition adds one frame and each episode four: twice the capacity (plus a
        // margin) keeps every frame a live transition refers to.
        let frame_cap = 2 * capacity + 8;
        Replay {
            frame_len,
            frames: vec![0; frame_cap * frame_len],
            frame_cap,
            next_frame: 0,
            items: Vec::with_capacity(capacity),
            cap: capacity,
            next: 0,
        }
    }

    pub fn len(&self) -> usize {
        self.items.len()
    }
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Stores a frame; returns its id.
    pub fn add_frame(&mut self, f: &[u8]) -> u64 {
        assert_eq!(f.len(), self.frame_len, "frame size");
        let id = self.next_frame;
        let slot = (id % self.frame_cap as u64) as usize;
        self.frames[slot * self.frame_len..(slot + 1) * self.frame_len].copy_from_slice(f);
        self.next_frame += 1;
        id
    }

    /// Stores (s, a, r, s') with s as 4 frame ids, the actions before s (`prevs`), the
    /// supervised policy's action in s and s' as s shifted by the new frame.
    #[allow(clippy::too_many_arguments)]
    pub fn push(
        &mut self,
        obs: [u64; 4],
        prevs: Prevs,
        action: usize,
        expert: usize,
        reward: f64,
        next_frame: u64,
        done: bool,
    ) {
        let t = Transition {
            frames: [obs[0], obs[1], obs[2], obs[3], next_frame],
            prevs: prevs.map(|p| p.map_or(255, |p| p as u8)),
            action: action as u8,
            expert: expert as u8,
            reward: reward as f32,
            done,
        };
        if self.items.len() < self.cap {
            self.items.push(t);
        } else {
            self.items[self.next] = t;
        }
        self.next = (self.next + 1) % self.cap;
    }

    fn frame(&self, id: u64) -> &[u8] {
        debug_assert!(self.next_frame - id <= self.frame_cap as u64, "frame overwritten");
        let slot = (id % self.frame_cap as u64) as usize;
        &self.frames[slot * self.frame_len..(slot + 1) * self.frame_len]
    }

    /// A uniform batch: (s, a, r, s', done) with s and s' as N × 4 × frame bytes.
    pub fn sample(&self, n: usize, rng: &mut Rng) -> Batch {
        let mut b = Batch {
            obs: Vec::with_capacity(n * 4 * self.frame_len),
            next: Vec::with_capacity(n * 4 * self.frame_len),
            prevs: vec![],
            actions: vec![],
            experts: vec![],
            rewards: vec![],
            done: vec![],
        };
        for _ in 0..n {
            let t = &self.items[(rng.next_u64() % self.items.len() as u64) as usize];
            for &id in &t.frames[..4] {
                b.obs.extend_from_slice(self.frame(id));
            }
            for &id in &t.frames[1..] {
                b.next.extend_from_slice(self.frame(id));
            }
            b.prevs.push(t.prevs.map(|p| (p < 10).then_some(p as usize)));
            b.actions.push(t.action as i64);
            b.experts.push(t.expert as i64);
            b.rewards.push(t.reward);
            b.done.push(if t.done { 1.0 } else { 0.0 });
        }
        b
    }
}

pub struct Batch {
    pub obs: Vec<u8>,
    pub next: Vec<u8>,
    /// The actions before s, most recent first (s' has `actions` before these).
    pub prevs: Vec<Prevs>,
    pub actions: Vec<i64>,
    pub experts: Vec<i64>,
    pub rewards: Vec<f32>,
    pub done: Vec<f32>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stacks_come_back_as_stored_and_old_ones_leave() {
        let mut r = Replay::new(3, 2);
        let ids: Vec<u64> = (0..4u8).map(|k| r.add_frame(&[k, k])).collect();
        let mut obs = [ids[0], ids[1], ids[2], ids[3]];
        for k in 4..10u8 {
            let f = r.add_frame(&[k, 100 + k]);
            let prev = |j: u8| (k > 4 + j).then_some((k - 1 - j) as usize);
            r.push(obs, [prev(0), prev(1), prev(2)], k as usize, (k as usize + 1) % 10, k as f64, f, k == 9);
            obs = [obs[1], obs[2], obs[3], f];
        }
        assert_eq!(r.len(), 3);
        let mut rng = Rng::new(1);
        for _ in 0..20 {
            let b = r.sample(1, &mut rng);
            let a = b.actions[0] as u8;
            // Only the last three transitions (actions 7, 8, 9) remain.
            assert!((7..=9).contains(&a));
            // s' = s shifted by one frame plus the new frame (a, 100 + a).
            assert_eq!(&b.next[..6], &b.obs[2..]);
            assert_eq!(&b.next[6..], &[a, 100 + a]);
            assert_eq!(b.rewards[0], a as f32);
            assert_eq!(b.experts[0], (a as i64 + 1) % 10);
            assert_eq!(b.prevs[0], [Some(a as usize - 1), Some(a as usize - 2), (a > 6).then_some(a as usize - 3)]);
            assert_eq!(b.done[0], if a == 9 { 1.0 } else { 0.0 });
        }
    }
}
