//! Captures: frames in memory and capture folders on disk — ScanNet/Atlas sequence folders
//! (`color/`, `depth/` in mm, `labels/`, `pose/`, `intrinsics.txt`) with nerfstudio, TUM and
//! stella_vslam files beside them, written by [`writer`] and read back by [`reader`] (which
//! also reads ScanNet's own layout).
//!
//! | module | what |
//! |---|---|
//! | [`captured`] | `CapturedFrame`: one shot of one camera, with its views |
//! | [`writer`] | `CaptureWriter`: frames into sequence folders, atomic, images in parallel |
//! | [`formats`] | the text formats: poses, intrinsics, TUM, nerfstudio, stella_vslam |
//! | [`reader`] | `Sequence`: a sequence folder read back frame by frame |

pub mod captured;
pub mod formats;
pub mod reader;
pub mod writer;

pub use captured::{CapturedFrame, FrameKind, ViewFrame};
pub use reader::{
    DatasetError, ProjectionHint, ReadOptions, Sequence, find_sequences, read_tum, tum_pose,
};
pub use writer::{CameraInfo, CaptureWriter, ExportError, WriteOptions};
