//! The view_recognizer node's logic, without DDS: a mono8 image in, the four class
//! probabilities with the image's header out. `main.rs` wires it to the runtime; tests wire
//! it to channels.

use crate::model::Net;
use crate::msf;
use sononav_msgs::sensor_msgs::{Image, ImageError};
use sononav_msgs::sononav_msgs::ViewRecognition;
use tch::Tensor;

/// Why an input image was dropped.
#[derive(Debug, thiserror::Error)]
pub enum DropReason {
    #[error("encoding {0:?} is not supported (mono8/8UC1 expected)")]
    Encoding(String),
    #[error("image is {w}×{h}, the recognizer expects {want}×{want} (/us/image after us_image)")]
    Size { w: u32, h: u32, want: usize },
    #[error(transparent)]
    Image(#[from] ImageError),
}

/// A loaded network and its input buffer.
pub struct Recognizer {
    net: Net,
    /// The source image size the node accepts (150 on `/us/image`).
    pub image_size: usize,
    pixels: Vec<u8>,
    input: Vec<f32>,
}

impl Recognizer {
    pub fn new(net: Net, image_size: usize) -> Recognizer {
        let s = net.config.input;
        Recognizer { net, image_size, pixels: vec![], input: vec![0.0; 3 * s * s] }
    }

    pub fn net(&self) -> &Net {
        &self.net
    }

    /// Class probabilities of one `w × h` mono8 image.
    pub fn probabilities(&mut self, img: &[u8], w: usize, h: usize) -> [f32; 4] {
        let s = self.net.config.input;
        msf::input(img, w, h, s, self.net.config.msf, &mut self.input);
        let x = Tensor::from_slice(&self.input).view([1, 3, s as i64, s as i64]).to_device(self.net.vs.device());
        let p = self.net.probabilities(&x).to_device(tch::Device::Cpu).view([-1]);
        let v = Vec::<f32>::try_from(p).expect("4 float probabilities");
        [v[0], v[1], v[2], v[3]]
    }

    /// Checks the message and recognizes it; the output keeps the input's header.
    pub fn process(&mut self, img: &Image) -> Result<ViewRecognition, DropReason> {
        if !matches!(img.encoding.as_str(), "mono8" | "8UC1") {
            return Err(DropReason::Encoding(img.encoding.clone()));
        }
        img.validate()?;
        let (w, h) = (img.width as usize, img.height as usize);
        if w != self.image_size || h != self.image_size {
            return Err(DropReason::Size { w: img.width, h: img.height, want: self.image_size });
        }
        let step = img.step as usize;
        self.pixels.clear();
        for r in 0..h {
            self.pixels.extend_from_slice(&img.data[r * step..r * step + w]);
        }
        let px = std::mem::take(&mut self.pixels);
        let p = self.probabilities(&px, w, h);
        self.pixels = px;
        let predicted = (0..4).max_by(|&a, &b| p[a].total_cmp(&p[b])).expect("4 classes") as u8;
        Ok(ViewRecognition { header: img.header.clone(), probabilities: p, predicted })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Arch, ModelConfig};
    use sononav_msgs::std_msgs::Header;

    fn header(ns: i64) -> Header {
        Header { stamp: sononav_msgs::builtin_interfaces::Time::from_nanos(ns), frame_id: "probe".into() }
    }

    #[test]
    fn bad_images_are_dropped_with_a_reason_and_good_ones_keep_their_stamp() {
        let net = Net::new(
            ModelConfig { arch: Arch::Small, input: 32, msf: true, width: 4, grid: 1, background_logit: 0.0 },
            tch::Device::Cpu,
        )
        .unwrap();
        let mut rec = Recognizer::new(net, 150);
        let good = Image::mono8(header(5), 150, 150, vec![100; 150 * 150]);
        let mut wrong_size = Image::mono8(header(6), 100, 150, vec![0; 100 * 150]);
        let mut short = good.clone();
        short.header = header(7);
        short.data.truncate(1000);
        let mut rgb = good.clone();
        rgb.header = header(8);
        rgb.encoding = "rgb8".into();
        let mut float = Image::float32(header(9), 150, 150, &vec![f32::NAN; 150 * 150]);
        float.header = header(9);
        wrong_size.header = header(6);
        let mut io = sononav_msgs::node::Channel::<Image, ViewRecognition>::new([good, wrong_size, short, rgb, float]);
        futures::executor::block_on(sononav_msgs::node::run_map(&mut io, |img| rec.process(img)));
        assert_eq!(io.out.len(), 1);
        assert_eq!(io.out[0].header.stamp.to_nanos(), 5);
        let s: f32 = io.out[0].probabilities.iter().sum();
        assert!((s - 1.0).abs() < 1e-5);
        let stamps: Vec<i64> = io.drops.iter().map(|d| d.0).collect();
        assert_eq!(stamps, [6, 7, 8, 9]);
        assert!(io.drops[0].1.contains("100×150"), "{}", io.drops[0].1);
        assert!(io.drops[2].1.contains("rgb8") && io.drops[3].1.contains("32FC1"));
    }
}
