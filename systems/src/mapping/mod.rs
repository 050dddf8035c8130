//! Mapping (thesis chapter 3: posed images → 3D mesh → F-score): a sparse TSDF volume in
//! voxblox / Open3D VoxelBlockGrid style, deterministic data-parallel integrators for
//! pinhole and equirectangular depth, marching cubes with PLY files, and the Atlas /
//! NeuralRecon evaluation. See docs/mapping.md.
//!
//! | module | what |
//! |---|---|
//! | [`volume`] | hashed 8³ voxel blocks: TSDF, weight, colour; memory accounting |
//! | [`frame`] | posed pinhole / ERP frames and their projections |
//! | [`integrate`] | projective TSDF update, allocation, free-space carving |
//! | [`marching_cubes`] | watertight, incremental marching cubes over blocks |
//! | [`mesh`] | coloured triangle meshes, PLY write and read |
//! | [`depth`] | depth sources: ground truth, Kinect v1 noise, the estimator hook |
//! | [`pose_drift`] | pose sources: ground truth, random-walk drift |
//! | [`evaluation`] | accuracy, completeness, precision, recall, F-score, Chamfer; visibility culling |
//! | [`dataset`] | ScanNet / capture folder reader, `fuse_sequence` |
//! | [`picture`] | a top-down picture of a map over the floor plan |

pub mod dataset;
pub mod depth;
pub mod evaluation;
pub mod frame;
pub mod integrate;
pub mod marching_cubes;
pub mod mesh;
pub mod picture;
pub mod pose_drift;
pub mod volume;

#[cfg(test)]
mod scene_tests;

pub use dataset::{DatasetError, FuseOptions, FuseReport, Sequence, find_sequences, fuse_sequence};
pub use depth::{DepthEstimator, DepthModel, SensorNoise, SensorPreset};
pub use evaluation::{EvalOptions, EvalReport, Sampling, VisibilityCuller, evaluate_meshes};
pub use frame::{DepthFrame, Frame, FrameError, Projection};
pub use integrate::{IntegrationOptions, IntegrationStats, PixelLookup, Weighting, integrate};
pub use marching_cubes::{MeshExtractor, MeshOptions, extract_mesh};
pub use mesh::{ColouredMesh, PlyError};
pub use pose_drift::{DriftModel, PoseSource};
pub use volume::{BlockKey, MemoryUsage, TsdfConfig, TsdfVolume, VolumeError};
