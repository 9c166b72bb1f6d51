//! The object-centric memory: mapped objects, their voxels and features, and the scene graph
//! over them. Pure algorithms: no I/O (the SQLite store is the only adapter, in `store`).

pub mod association;
pub mod floor;
pub mod footprint;
pub mod graph_json;
pub mod map;
pub mod mapping;
pub mod object;
pub mod obsolete;
pub mod scene_graph;
pub mod store;
pub mod update;
