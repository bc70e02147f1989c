//! The sim_probe node's logic without DDS (pose mode): `/probe/target_pose` moves the probe
//! (placed on the skin, tilt-limited); every tick publishes the image at the current pose on
//! `/us/image_raw` and the pose on `/probe/pose`, both with the tick's stamp. `main.rs` wires it
//! to the runtime; tests wire it to channels.

use crate::geom::{Pose, PoseError};
use crate::imaging::{ImagingParams, Slicer};
use crate::kinematics::ProbeKinematics;
use sononav_msgs::builtin_interfaces::Time;
use sononav_msgs::geometry_msgs::PoseStamped;
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::std_msgs::Header;

/// Why a target pose was not applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TargetError {
    #[error("target pose rejected: {0}")]
    Pose(#[from] PoseError),
    #[error("target pose tilts {0:.1}° from vertical, beyond the {1:.1}° limit")]
    Tilt(f64, f64),
    #[error("target pose is in frame {0:?}, expected {1:?}")]
    Frame(String, String),
}

/// One tick's output.
#[derive(Debug, Clone)]
pub struct Output {
    pub image: Image,
    pub pose: PoseStamped,
}

/// The simulated probe: a virtual patient, the imaging model and the current pose.
pub struct SimProbe {
    slicer: Slicer,
    kin: ProbeKinematics,
    params: ImagingParams,
    pose: Pose,
    world_frame: String,
    probe_frame: String,
    buf: Vec<u8>,
}

pub use scan_model::msg::{from_msg, to_msg};

impl SimProbe {
    /// `initial` is placed on the skin (None: upright over the middle of the patient).
    pub fn new(slicer: Slicer, kin: ProbeKinematics, params: ImagingParams, initial: Option<Pose>) -> SimProbe {
        let pose = match initial {
            Some(p) => kin.on_skin(&p),
            None => {
                let (bx, by) = kin.skin.bounds();
                kin.upright((bx[0] + bx[1]) / 2.0, (by[0] + by[1]) / 2.0, 0.0)
            }
        };
        let buf = vec![0; params.width * params.height];
        SimProbe { slicer, kin, params, pose, world_frame: "lbr_link_0".into(), probe_frame: "probe".into(), buf }
    }

    pub fn pose(&self) -> Pose {
        self.pose
    }

    pub fn frames(mut self, world: &str, probe: &str) -> SimProbe {
        self.world_frame = world.into();
        self.probe_frame = probe.into();
        self
    }

    /// Moves to `target` (its x, y and orientation; z follows the skin). NaN, non-unit
    /// quaternions, other frames and tilts beyond the limit are refused and the probe stays.
    pub fn set_target(&mut self, target: &PoseStamped) -> Result<Pose, TargetError> {
        if !target.header.frame_id.is_empty() && target.header.frame_id != self.world_frame {
            return Err(TargetError::Frame(target.header.frame_id.clone(), self.world_frame.clone()));
        }
        let p = from_msg(&target.pose)?;
        if p.tilt() > self.kin.max_tilt_rad + 1e-9 {
            return Err(TargetError::Tilt(p.tilt().to_degrees(), self.kin.max_tilt_rad.to_degrees()));
        }
        self.pose = self.kin.on_skin(&p);
        Ok(self.pose)
    }

    /// The image and pose at the current pose, stamped `stamp`.
    pub fn tick(&mut self, stamp: Time) -> Output {
        self.slicer.slice_into(&self.pose, &self.params, &mut self.buf);
        let image = Image::mono8(
            Header { stamp, frame_id: self.probe_frame.clone() },
            self.params.width as u32,
            self.params.height as u32,
            self.buf.clone(),
        );
        let pose =
            PoseStamped { header: Header { stamp, frame_id: self.world_frame.clone() }, pose: to_msg(&self.pose) };
        Output { image, pose }
    }
}

/// What the node waits on.
#[derive(Debug, Clone)]
pub enum Event {
    /// Time to publish, with the stamp to use.
    Tick(Time),
    Target(PoseStamped),
}

/// The node's inputs and outputs.
#[allow(async_fn_in_trait)]
pub trait Io {
    /// The next event, or `None` at shutdown.
    async fn next(&mut self) -> Option<Event>;
    fn publish(&mut self, out: Output);
    fn rejected(&mut self, err: &TargetError);
}

/// Runs until the input ends.
pub async fn run<I: Io>(io: &mut I, sim: &mut SimProbe) {
    while let Some(ev) = io.next().await {
        match ev {
            Event::Tick(stamp) => {
                let out = sim.tick(stamp);
                io.publish(out);
            }
            Event::Target(t) => {
                if let Err(e) = sim.set_target(&t) {
                    io.rejected(&e);
                }
            }
        }
    }
}
