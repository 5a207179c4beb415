//! The one vocabulary every crate of the benchmark shares.
//!
//! * [`camera`]: [`Camera`] with COLMAP's camera models ([`CameraModel`]: `SIMPLE_PINHOLE`,
//!   `PINHOLE`, `SIMPLE_RADIAL`, `RADIAL`, `OPENCV`, `FULL_OPENCV`), with COLMAP's parameter
//!   order and semantics, projection (`img_from_cam`) and unprojection (`cam_from_img`, with
//!   iterative undistortion that reports failure outside the model's valid domain).
//! * [`transform`]: [`Rigid3`] and [`Sim3`], always named `b_from_a` (`cam_from_world`), and the
//!   Umeyama similarity fit.
//! * [`colmap`]: the COLMAP sparse model ([`Reconstruction`]: cameras, images, points3D) read and
//!   written in both the text and the binary format, round-trip exact.
//! * [`ply`]: triangle meshes and point clouds in PLY, ASCII and binary little-endian.
//!
//! # Conventions (the contract between renderer, sfm and evaluate)
//! * Image: x right, y down. The centre of the top-left pixel is at (0.5, 0.5), so pixel (i, j)
//!   covers [i, i+1) x [j, j+1) and the image spans [0, width] x [0, height]. This is COLMAP's.
//! * Camera: x right, y down, z forward (looking direction). `cam_from_world` maps world points
//!   into the camera frame; a camera centre is `cam_from_world.inverse().translation`.
//! * World: local east-north-up, metres.

pub mod camera;
pub mod colmap;
pub mod ply;
pub mod transform;

pub use camera::{Camera, CameraId, CameraModel, Projection, UndistortError};
pub use colmap::{Image, ImageId, Point2D, Point3D, Point3DId, Reconstruction, TrackElement};
pub use glam::{DMat3, DQuat, DVec2, DVec3};
pub use ply::{PlyData, PlyFormat, PointCloudWriter};
pub use transform::{Rigid3, Sim3};
