//! us_image: ultrasound frames into sononav. Inputs: OpenIGTLink IMAGE messages from a server
//! such as PLUS (TCP, default port 18944; header versions 1 and 2, uint8/uint16/float32 and
//! the other scalar types, the image-to-RAS matrix and spacing), or images relayed from a
//! frame-grabber topic. Output: the policy's image, mono8, 150 × 150 at 0.5 mm per pixel
//! (DESIGN.md §3, §11).
//!
//! - [`igtl`]: the wire format (header, CRC-64, IMAGE bodies, metadata).
//! - [`client`]: a TCP client with reconnect and exponential backoff.
//! - [`process`]: crop (pixels or mm), conversion to mono8, resampling to the policy's grid.
//! - [`node`]: the node's logic without DDS (IMAGE or relayed frame → `/us/image`).
//!
//! Units: spacing and crops in mm where named so, pixels otherwise; stamps in ns.

pub mod client;
pub mod igtl;
pub mod node;
pub mod process;
