//! Shared by the integration tests: the real neck image and the official code's map of it.

use confidence_map::{npy, png_gray};
use sononav_msgs::testdata;

/// The neck image and its official map, or None when the shared data is absent (`testdata`
/// says that the test skips, and fails it under CI).
pub fn neck() -> Option<(png_gray::GrayImage, npy::Array2)> {
    let png = testdata::shared("confidence_map/neck_input.png")?;
    let res = testdata::shared("confidence_map/neck_result.npy")?;
    let img = png_gray::read(&png).expect("the neck image decodes");
    let reference = npy::read(std::fs::File::open(res).expect("the official map opens")).expect("the map parses");
    Some((img, reference))
}
