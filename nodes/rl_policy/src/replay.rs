//! Experience replay that stores each frame once: an observation is 4 frame indices, the next
//! observation drops the oldest and adds the step's new frame. FIFO; sampling is uniform.

use crate::env::MAX_PREV_ACTIONS;
use scan_model::Rng;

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

    /// (action taken, supervised label) of every transition held, oldest first.
    #[cfg(test)]
    pub(crate) fn actions_and_experts(&self) -> Vec<(u8, u8)> {
        self.items.iter().map(|t| (t.action, t.expert)).collect()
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

impl Replay {
    /// Writes the memory (its transitions and the frames they can refer to) for a checkpoint.
    pub fn write(&self, w: &mut crate::ckpt::Writer) {
        w.usize(self.frame_len);
        w.usize(self.cap);
        w.u64(self.next_frame);
        w.usize(self.next);
        w.usize(self.items.len());
        for t in &self.items {
            t.frames.iter().for_each(|&f| w.u64(f));
            w.buf.extend_from_slice(&t.prevs);
            w.buf.extend_from_slice(&[t.action, t.expert]);
            w.u64(t.reward.to_bits() as u64);
            w.bool(t.done);
        }
        // Only the ring's slots written so far.
        let used = (self.next_frame.min(self.frame_cap as u64) as usize) * self.frame_len;
        w.bytes(&self.frames[..used]);
    }

    /// Reads a memory written by [`Replay::write`] for `capacity` transitions of
    /// `frame_len`-byte frames (the run's settings; anything else is an error).
    pub fn read(
        r: &mut crate::ckpt::Reader,
        capacity: usize,
        frame_len: usize,
    ) -> Result<Replay, crate::ckpt::CkptError> {
        use crate::ckpt::CkptError;
        r.expect(frame_len as u64, "replay frame size")?;
        r.expect(capacity as u64, "replay capacity")?;
        let mut m = Replay::new(capacity, frame_len);
        m.next_frame = r.u64("replay frame counter")?;
        m.next = r.usize("replay position")?;
        let n = r.count(5 * 8 + MAX_PREV_ACTIONS + 2 + 8 + 1, "replay transitions")?;
        if n > capacity || m.next >= capacity.max(1) || (n < capacity && m.next != n % capacity) {
            return Err(CkptError::Invalid("replay transitions"));
        }
        for _ in 0..n {
            let mut frames = [0u64; 5];
            for f in &mut frames {
                *f = r.u64("replay transition")?;
                if *f >= m.next_frame || m.next_frame - *f > m.frame_cap as u64 {
                    return Err(CkptError::Invalid("replay frame id"));
                }
            }
            let mut prevs = [0u8; MAX_PREV_ACTIONS];
            prevs.copy_from_slice(r.bytes_of_raw(MAX_PREV_ACTIONS, "replay transition")?);
            let ae = r.bytes_of_raw(2, "replay transition")?;
            let (action, expert) = (ae[0], ae[1]);
            let reward = f32::from_bits(
                u32::try_from(r.u64("replay reward")?).map_err(|_| CkptError::Invalid("replay reward"))?,
            );
            let done = r.bool("replay transition")?;
            if action >= 10 || expert >= 10 || prevs.iter().any(|&p| p >= 10 && p != 255) {
                return Err(CkptError::Invalid("replay action"));
            }
            m.items.push(Transition { frames, prevs, action, expert, reward, done });
        }
        let used = (m.next_frame.min(m.frame_cap as u64) as usize) * frame_len;
        m.frames[..used].copy_from_slice(r.bytes_of(used, "replay frames")?);
        Ok(m)
    }
}

/// Expert-labelled states kept for the whole run (DAgger's aggregated data set): a uniform
/// reservoir sample (Vitter's algorithm R) of every state the training visited, the
/// supervised phase's included, with the supervised policy's action there. Unlike the FIFO
/// replay it does not forget the early states.
pub struct Aggregate {
    /// Bytes of one state (its stacked frames).
    state_len: usize,
    states: Vec<u8>,
    prevs: Vec<[u8; MAX_PREV_ACTIONS]>,
    experts: Vec<u8>,
    cap: usize,
    /// States offered so far.
    seen: u64,
}

impl Aggregate {
    pub fn new(capacity: usize, state_len: usize) -> Aggregate {
        Aggregate { state_len, states: vec![], prevs: vec![], experts: vec![], cap: capacity, seen: 0 }
    }
    pub fn len(&self) -> usize {
        self.experts.len()
    }
    pub fn is_empty(&self) -> bool {
        self.experts.is_empty()
    }

    /// Offers a visited state (its frames), the actions before it and the expert's label.
    pub fn offer(&mut self, state: &[u8], prevs: Prevs, expert: usize, rng: &mut Rng) {
        assert_eq!(state.len(), self.state_len, "state size");
        self.seen += 1;
        let slot = if self.experts.len() < self.cap {
            self.states.extend_from_slice(state);
            self.prevs.push([0; MAX_PREV_ACTIONS]);
            self.experts.push(0);
            self.experts.len() - 1
        } else {
            let j = rng.next_u64() % self.seen;
            if j >= self.cap as u64 {
                return;
            }
            j as usize
        };
        self.states[slot * self.state_len..(slot + 1) * self.state_len].copy_from_slice(state);
        self.prevs[slot] = prevs.map(|p| p.map_or(255, |p| p as u8));
        self.experts[slot] = expert as u8;
    }

    /// A uniform batch: states (N × state bytes), the actions before them, expert labels.
    pub fn sample(&self, n: usize, rng: &mut Rng) -> (Vec<u8>, Vec<Prevs>, Vec<i64>) {
        let (mut s, mut p, mut e) = (Vec::with_capacity(n * self.state_len), vec![], vec![]);
        for _ in 0..n {
            let i = (rng.next_u64() % self.experts.len() as u64) as usize;
            s.extend_from_slice(&self.states[i * self.state_len..(i + 1) * self.state_len]);
            p.push(self.prevs[i].map(|b| (b < 10).then_some(b as usize)));
            e.push(self.experts[i] as i64);
        }
        (s, p, e)
    }

    pub fn write(&self, w: &mut crate::ckpt::Writer) {
        w.usize(self.state_len);
        w.usize(self.cap);
        w.u64(self.seen);
        w.bytes(&self.states);
        w.bytes(&self.prevs.concat());
        w.bytes(&self.experts);
    }

    pub fn read(
        r: &mut crate::ckpt::Reader,
        capacity: usize,
        state_len: usize,
    ) -> Result<Aggregate, crate::ckpt::CkptError> {
        use crate::ckpt::CkptError;
        r.expect(state_len as u64, "aggregate state size")?;
        r.expect(capacity as u64, "aggregate capacity")?;
        let seen = r.u64("aggregate count")?;
        let states = r.bytes("aggregate states")?.to_vec();
        let prevs = r.bytes("aggregate previous actions")?;
        let experts = r.bytes("aggregate labels")?.to_vec();
        let n = experts.len();
        if n > capacity
            || (n as u64) > seen
            || (n < capacity && n as u64 != seen)
            || states.len() != n * state_len
            || prevs.len() != n * MAX_PREV_ACTIONS
            || experts.iter().any(|&e| e >= 10)
        {
            return Err(CkptError::Invalid("aggregate"));
        }
        let prevs = prevs.chunks_exact(MAX_PREV_ACTIONS).map(|c| c.try_into().expect("chunk")).collect();
        Ok(Aggregate { state_len, states, prevs, experts, cap: capacity, seen })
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
