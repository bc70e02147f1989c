//! The us_image node: OpenIGTLink IMAGE messages from a server (`source:=igtl`, e.g. a PLUS
//! server on port 18944) or a frame-grabber topic (`source:=relay`) → `/us/image` (mono8,
//! 150 × 150 at 0.5 mm, stamped). Bad frames are dropped with a warning; a lost server is
//! retried with backoff.

use anyhow::{Context, bail};
use serde::{Deserialize, Serialize};
use sononav_msgs::sensor_msgs::Image;
use sononav_runtime::{Inputs, RosArgs, RosNode, qos};
use us_image::client::Client;
use us_image::node::{UsImage, params};

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Config {
    /// igtl or relay.
    source: String,
    igtl_host: String,
    igtl_port: i64,
    /// Only IMAGE messages from this device (empty = any).
    igtl_device: String,
    relay_topic: String,
    /// Pixel spacing of relayed frames (mm, x and y).
    relay_spacing_mm: Vec<f64>,
    image_topic: String,
    /// [top, left, height, width] in pixels, or in mm; empty = the whole frame.
    crop_px: Vec<i64>,
    crop_mm: Vec<f64>,
    out_size: i64,
    out_spacing_mm: f64,
    frame_id: String,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            source: "igtl".into(),
            igtl_host: "127.0.0.1".into(),
            igtl_port: 18944,
            igtl_device: String::new(),
            relay_topic: "/us/image_raw".into(),
            relay_spacing_mm: vec![0.5, 0.5],
            image_topic: "/us/image".into(),
            crop_px: vec![],
            crop_mm: vec![],
            out_size: 150,
            out_spacing_mm: 0.5,
            frame_id: "probe".into(),
        }
    }
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> anyhow::Result<()> {
    let (mut node, cfg) = RosNode::start("us_image", RosArgs::from_env()?, &Config::default())?;
    let p = params(&cfg.crop_px, &cfg.crop_mm, cfg.out_size, cfg.out_spacing_mm)?;
    let core = UsImage { params: p, frame_id: cfg.frame_id.clone() };
    let out = node.publisher::<Image>(&cfg.image_topic, qos::sensor_data())?;
    match cfg.source.as_str() {
        "relay" => {
            let [sx, sy] =
                <[f64; 2]>::try_from(cfg.relay_spacing_mm.as_slice()).ok().context("relay_spacing_mm: [x, y] in mm")?;
            let mut input =
                Inputs::new()?.topic(node.subscription::<Image>(&cfg.relay_topic, qos::sensor_data())?, |i| i);
            tracing::info!("relaying {} → {}", cfg.relay_topic, out.topic());
            while let Some(img) = input.recv().await {
                match core.relay(&img, [sx, sy]) {
                    Ok(m) => out.send(m),
                    Err(e) => tracing::warn!("dropped a frame stamped {} ns: {e}", img.header.stamp.to_nanos()),
                }
            }
        }
        "igtl" => {
            let port = u16::try_from(cfg.igtl_port).context("igtl_port 1…65535")?;
            let addr = format!("{}:{port}", cfg.igtl_host);
            let device = cfg.igtl_device.clone();
            // The client blocks on its socket: a thread of its own, frames over a channel.
            let (tx, rx) = tokio::sync::mpsc::channel(4);
            std::thread::spawn(move || {
                let mut client = Client::new(&addr);
                let mut was_up = false;
                loop {
                    match client.next_image() {
                        Ok(m) => {
                            if !was_up {
                                tracing::info!("receiving OpenIGTLink images from {addr}");
                                was_up = true;
                            }
                            if !device.is_empty() && m.0.device != device {
                                continue;
                            }
                            if tx.blocking_send(m).is_err() {
                                return;
                            }
                        }
                        Err(e) => {
                            if was_up || !client.connected() {
                                tracing::warn!("OpenIGTLink {addr}: {e}");
                            }
                            was_up = client.connected();
                            if tx.is_closed() {
                                return;
                            }
                        }
                    }
                }
            });
            tracing::info!("OpenIGTLink client → {}", out.topic());
            // Each frame, then one `None` when the client thread has stopped.
            let frames = futures::stream::unfold(Some(rx), |rx| async move {
                let mut rx = rx?;
                match rx.recv().await {
                    Some(m) => Some((Some(m), Some(rx))),
                    None => Some((None, None)),
                }
            });
            let mut input = Inputs::new()?.stream(frames);
            while let Some(m) = input.recv().await {
                let Some((h, img)) = m else { bail!("the OpenIGTLink client stopped") };
                match core.from_igtl(&h, &img, node.now()) {
                    Ok(msg) => out.send(msg),
                    Err(e) => tracing::warn!("dropped an IMAGE from {}: {e}", h.device),
                }
            }
        }
        s => bail!("source {s:?}: igtl or relay"),
    }
    Ok(())
}
