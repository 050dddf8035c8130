//! panofleet-reconstruction (thesis chapter 3: posed images → 3D mesh → F-score): a sparse
//! TSDF volume in voxblox / Open3D VoxelBlockGrid style, deterministic data-parallel
//! integrators for pinhole and equirectangular depth behind one fusion front door
//! ([`fusion`]), marching cubes, one mesh type with its PLY files, the Atlas / NeuralRecon
//! evaluation against the scene's ground truth, and capture folders written and read. It
//! uses no ECS: the Map stage (`panofleet-mapping`) is a thin system over it. See
//! docs/mapping.md.
//!
//! | module | what |
//! |---|---|
//! | [`volume`] | hashed 8³ voxel blocks: TSDF, weight, colour; memory accounting |
//! | [`frame`] | posed pinhole / ERP frames and their projections |
//! | [`fusion`] | the front door: one posed image through depth source, pose source, mask, integrator |
//! | [`integrate`] | projective TSDF update, allocation, free-space carving |
//! | [`marching_cubes`] | watertight, incremental marching cubes over blocks |
//! | [`mesh`] | the one mesh type and point clouds, PLY write and read |
//! | [`depth`] | depth sources: ground truth, Kinect v1 noise, stereo, the estimator hook |
//! | [`stereo`] | depth from colour: the sphere sweep (ERP) and the plane sweep (pinhole), one method |
//! | [`depth_eval`] | estimated depth against the truth: completeness, AbsRel, RMSE, δ < 1.25, per surface kind |
//! | [`pose_drift`] | pose sources: ground truth, random-walk drift |
//! | [`trajectory_eval`] | an estimated trajectory against the truth: ATE after Sim(3)/SE(3) alignment, RPE per metre (evo's conventions) |
//! | [`ground_truth`] | the static scene's surfaces as the mesh and points maps are scored against |
//! | [`evaluation`] | accuracy, completeness, precision, recall, F-score, Chamfer; visibility culling |
//! | [`capture`] | captured frames; capture folders written and read (ScanNet / Atlas layout) |
//! | [`sequence_fusion`] | a whole capture folder fused through the front door (`panofleet fuse`) |
//! | [`picture`] | a top-down picture of a map over the floor plan |

pub mod capture;
pub mod depth;
pub mod depth_eval;
pub mod evaluation;
pub mod frame;
pub mod fusion;
pub mod ground_truth;
pub mod integrate;
pub mod marching_cubes;
pub mod mesh;
pub mod picture;
pub mod pose_drift;
pub mod sequence_fusion;
pub mod stereo;
pub mod trajectory_eval;
pub mod volume;

#[cfg(test)]
mod scene_tests;

pub use capture::{DatasetError, Sequence, find_sequences};
pub use depth::{DepthEstimator, DepthModel, EstimatedDepth, SensorNoise, SensorPreset};
pub use evaluation::{EvalOptions, EvalReport, Sampling, VisibilityCuller, evaluate_meshes};
pub use frame::{DepthFrame, Frame, FrameError, FrameKey, PosedImage, Projection};
pub use fusion::{FrameFusion, FusedImage, FusionError, FusionSettings};
pub use ground_truth::SceneSurfaces;
pub use integrate::{IntegrationOptions, IntegrationStats, PixelLookup, Weighting, integrate};
pub use marching_cubes::{MeshExtractor, MeshOptions, extract_mesh};
pub use mesh::{ColouredMesh, PlyError, PointCloud};
pub use pose_drift::{DriftModel, PoseSource};
pub use sequence_fusion::{FuseOptions, FuseReport, fuse_sequence};
pub use trajectory_eval::{Alignment, TrajectoryOptions, TrajectoryReport, evaluate_trajectory};
pub use volume::{BlockKey, MemoryUsage, TsdfConfig, TsdfVolume, VolumeError};
