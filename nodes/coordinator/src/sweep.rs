//! The checks of [`crate::checks`] in the node, where every sweep image is a robot move: the
//! pure chain runs on a worker thread, and each image it asks for (the probe upright at x, y
//! with a yaw) goes to the node as a request. The node sends the probe there in moves the
//! guard accepts ([`route`]), waits for it to arrive and for the first image stamped a settle
//! time after, and answers with that image; a move the robot refused or did not finish is
//! answered with no image, which the sweeps leave out as a frame that did not come.
//!
//! Units: metres and radians (`world_from_probe`), times in ns.

use crate::checks::{Checked, Checks, Imaging, check_search, placed};
use scan_model::geom::Quat;
use scan_model::{Pose, ProbeKinematics, StdView};
use std::sync::mpsc;

/// What the worker runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Job {
    /// The checks after a search ([`check_search`]).
    Check,
    /// The placement at the end ([`placed`]).
    Place,
}

/// How a job ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JobEnd {
    Checked(Checked),
    Placed(Pose),
}

/// What the worker wants now.
#[derive(Debug, Clone, PartialEq)]
pub enum Polled {
    /// An image with the probe upright here (world x, y in m, yaw in rad); the pose is the
    /// one to command ([`ProbeKinematics::upright`]).
    Request(Pose),
    Done(JobEnd),
    /// Still computing, or waiting for the answer to its request.
    Busy,
    /// The worker thread ended without a result (it panicked).
    Lost,
}

/// One job of the chain on its own thread. Dropping it lets the thread run out: every
/// request it makes after that is answered with no image.
pub struct Worker {
    requests: mpsc::Receiver<Pose>,
    replies: mpsc::Sender<Option<Vec<u8>>>,
    done: mpsc::Receiver<JobEnd>,
    waiting: bool,
    /// Images answered, and requests answered with none.
    pub imaged: u32,
    pub missed: u32,
}

impl Worker {
    /// Starts `job` for a search of `view` that ended at `end`.
    pub fn spawn(
        job: Job,
        view: StdView,
        end: Pose,
        kin: ProbeKinematics,
        cranial: [f64; 2],
        checks: Checks,
        imaging: Imaging,
    ) -> std::io::Result<Worker> {
        let (req_tx, requests) = mpsc::channel();
        let (replies, rep_rx) = mpsc::channel::<Option<Vec<u8>>>();
        let (done_tx, done) = mpsc::channel();
        std::thread::Builder::new().name("coordinator-checks".into()).spawn(move || {
            let image_at = |x: f64, y: f64, yaw: f64| {
                let asked = kin.upright(x, y, yaw);
                if req_tx.send(asked).is_err() {
                    return (asked, vec![]);
                }
                // An empty image has the wrong size: the sweeps leave it out.
                (asked, rep_rx.recv().ok().flatten().unwrap_or_default())
            };
            let end = match job {
                Job::Check => JobEnd::Checked(check_search(view, &end, &kin, cranial, &checks, imaging, image_at)),
                Job::Place => {
                    let plan = checks.place.unwrap_or_default();
                    JobEnd::Placed(placed(view, &end, &kin, cranial, &plan, imaging, image_at))
                }
            };
            let _ = done_tx.send(end);
        })?;
        Ok(Worker { requests, replies, done, waiting: false, imaged: 0, missed: 0 })
    }

    /// What the worker wants, without waiting.
    pub fn poll(&mut self) -> Polled {
        if self.waiting {
            return Polled::Busy;
        }
        match self.requests.try_recv() {
            Ok(p) => {
                self.waiting = true;
                return Polled::Request(p);
            }
            Err(mpsc::TryRecvError::Empty) => {}
            Err(mpsc::TryRecvError::Disconnected) => {}
        }
        match self.done.try_recv() {
            Ok(e) => Polled::Done(e),
            Err(mpsc::TryRecvError::Empty) => Polled::Busy,
            Err(mpsc::TryRecvError::Disconnected) => Polled::Lost,
        }
    }

    /// Whether a request waits for its answer.
    pub fn waiting(&self) -> bool {
        self.waiting
    }

    /// Answers the request: its image, or None where the probe did not get there.
    pub fn answer(&mut self, image: Option<Vec<u8>>) {
        if !std::mem::take(&mut self.waiting) {
            return;
        }
        if image.is_some() {
            self.imaged += 1
        } else {
            self.missed += 1
        }
        let _ = self.replies.send(image);
    }

    /// Waits for the job's end (tests and the in-process driver; a node polls).
    pub fn wait(mut self, mut serve: impl FnMut(&Pose) -> Option<Vec<u8>>) -> Option<JobEnd> {
        loop {
            match self.requests.recv() {
                Ok(p) => {
                    self.waiting = true;
                    let img = serve(&p);
                    self.answer(img);
                }
                Err(_) => return self.done.recv().ok(),
            }
        }
    }
}

/// Moves from `from` to `to` that each stay within `max_m` / `max_rad` (with a margin for the
/// skin's height under the straight line): positions along the line, on the skin, and
/// orientations between the two. The last is `to`.
pub fn route(kin: &ProbeKinematics, from: &Pose, to: &Pose, max_m: f64, max_rad: f64) -> Vec<Pose> {
    let (d, th) = from.distance(to);
    let n = (d / (0.8 * max_m)).max(th / (0.8 * max_rad)).ceil().max(1.0);
    let n = if n.is_finite() { n.min(1000.0) as usize } else { 1 };
    let (q0, mut q1) = (from.quat(), to.quat());
    if q0.dot(q1) < 0.0 {
        q1 = Quat { w: -q1.w, x: -q1.x, y: -q1.y, z: -q1.z };
    }
    let mut out: Vec<Pose> = (1..n)
        .map(|i| {
            let s = i as f64 / n as f64;
            let q = Quat {
                w: q0.w + s * (q1.w - q0.w),
                x: q0.x + s * (q1.x - q0.x),
                y: q0.y + s * (q1.y - q0.y),
                z: q0.z + s * (q1.z - q0.z),
            }
            .normalized();
            let t = std::array::from_fn(|a| from.translation[a] + s * (to.translation[a] - from.translation[a]));
            kin.on_skin(&Pose::new(q.to_matrix(), t))
        })
        .collect();
    out.push(*to);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_images::curved_back;

    #[test]
    fn a_route_ends_at_its_goal_in_moves_within_the_bound() {
        let kin = curved_back();
        let (max_m, max_rad) = (0.05, 30f64.to_radians());
        let mut rng = scan_model::Rng::new(5);
        for _ in 0..200 {
            let mut from = kin.random_upright(kin.skin.bounds(), &mut rng);
            // Tilted as a search can leave it.
            from = kin.apply(&from, scan_model::Action::ALL[6], 0.0, 20f64.to_radians()).0;
            let to = kin.random_upright(kin.skin.bounds(), &mut rng);
            let r = route(&kin, &from, &to, max_m, max_rad);
            assert_eq!(*r.last().unwrap(), to);
            let mut at = from;
            for p in &r {
                let (d, th) = at.distance(p);
                assert!(d <= max_m && th <= max_rad, "{d} m, {th} rad in {} moves", r.len());
                at = *p;
            }
        }
        let p = kin.upright(0.1, 0.1, 0.0);
        assert_eq!(route(&kin, &p, &p, max_m, max_rad), vec![p], "no move: the goal itself");
    }

    #[test]
    fn a_dropped_worker_runs_out_and_a_served_one_ends() {
        let kin = curved_back();
        let end = kin.upright(0.1, 0.15, 0.0);
        let checks = Checks::parse("ml").unwrap();
        let imaging = (150, 150, 0.0005);
        // Served with no images: the sweep finds nothing, the end stands.
        let w = Worker::spawn(Job::Check, StdView::Psl, end, kin.clone(), [0.0, 1.0], checks, imaging).unwrap();
        let mut asked = 0;
        let e = w.wait(|_| {
            asked += 1;
            None
        });
        assert_eq!(e, Some(JobEnd::Checked(Checked { pose: end, by_midline: false, by_levels: false })));
        assert_eq!(asked, 81 * 3, "the lateral sweep: 81 offsets × 3 along the spine");
        // Dropped while it waits: the thread runs out on its own.
        let mut w = Worker::spawn(Job::Place, StdView::Psl, end, kin, [0.0, 1.0], checks, imaging).unwrap();
        while !matches!(w.poll(), Polled::Request(_)) {
            std::thread::yield_now();
        }
        drop(w);
    }
}
