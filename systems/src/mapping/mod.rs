//! Mapping (thesis chapter 3: posed images → 3D mesh → F-score): a sparse TSDF volume in
//! voxblox / Open3D VoxelBlockGrid style, deterministic data-parallel integrators for
//! pinhole and equirectangular depth, marching cubes with PLY files, and (next) the Atlas /
//! NeuralRecon evaluation. See docs/mapping.md.
//!
//! | module | what |
//! |---|---|
//! | [`volume`] | hashed 8³ voxel blocks: TSDF, weight, colour; memory accounting |
//! | [`frame`] | posed pinhole / ERP frames and their projections |
//! | [`integrate`] | projective TSDF update, allocation, free-space carving |
//! | [`marching_cubes`] | watertight, incremental marching cubes over blocks |
//! | [`mesh`] | coloured triangle meshes, PLY write and read |

pub mod frame;
pub mod integrate;
pub mod marching_cubes;
pub mod mesh;
pub mod volume;


pub use frame::{DepthFrame, Frame, FrameError, Projection};
pub use integrate::{IntegrationOptions, IntegrationStats, Weighting, integrate};
pub use marching_cubes::{MeshExtractor, MeshOptions, extract_mesh};
pub use mesh::{ColouredMesh, PlyError};
pub use volume::{BlockKey, MemoryUsage, TsdfConfig, TsdfVolume, VolumeError};
