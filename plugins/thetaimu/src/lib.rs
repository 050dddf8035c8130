//! panofleet-thetaimu: the Theta-IMU capture format of the thesis's chapter 4 and
//! Appendix B — the protobuf messages, the `video_meta.pb3` writer and reader, the
//! frame–IMU time offset t_s (§4.3) and its automatic estimation from ERP phase correlation
//! against the gyroscope, and exports for Kalibr / EuRoC-style tools.
//!
//! | module | what |
//! |---|---|
//! | [`proto`] | prost messages of `proto/thetaimu.proto` (package `thetaimu`) |
//! | [`writer`] | `video_meta.pb3` as concatenated `VideoCaptureData` messages |
//! | [`reader`] | message-by-message reading with byte offsets in errors |
//! | [`sync`] | ERP phase correlation for yaw, t_s estimation against the gyro |
//! | [`fft`] | the FFT behind the phase correlation |
//! | [`export`] | EuRoC-style folder and Kalibr `imu.yaml` |
//! | [`session`] | record a running simulation into Theta-IMU folders |
//! | [`recording`] | a whole recording: video cameras, frames to skip, resumable manifest, the tick loop |

pub mod export;
pub mod fft;
pub mod proto;
pub mod reader;
pub mod recording;
pub mod session;
pub mod sync;
pub mod writer;

pub use prost;
pub use prost_types;

/// The `.proto` schema this crate writes (proto3, package `thetaimu`).
pub const PROTO_SCHEMA: &str = include_str!("../proto/thetaimu.proto");
