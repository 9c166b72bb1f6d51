//! Pure geometry kernels: poses, cameras, point clouds, voxels, neighbour search, clustering
//! and robust fitting. No I/O, no async, no ROS: everything here is plain data in, data out.

pub mod camera;
pub mod cloud;
pub mod image;
pub mod math;
