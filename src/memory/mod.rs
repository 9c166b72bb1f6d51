//! The object-centric memory: mapped objects, their voxels and features, and the scene graph
//! over them. Pure algorithms: no file I/O (the memory folder's SQLite store and keyframes are
//! the `store` adapter).

pub mod absence;
pub mod articulation;
pub mod association;
pub mod floor;
pub mod footprint;
pub mod free_space;
pub mod graph_json;
pub mod map;
pub mod mapping;
pub mod object;
pub mod obsolete;
pub mod scene_graph;
pub mod update;
