//! dovsg: dynamic open-vocabulary 3D scene graphs for long-term language-guided mobile
//! manipulation (a re-implementation of DovSG, Yan et al., RA-L 2025).
//!
//! Modules mirror the pipeline of `DESIGN.md`: pure algorithm cores (`geometry`, ...) and
//! adapters at the edge. Binaries and scripts use this library through `main.rs`.

pub mod bag;
pub mod bench;
pub mod config;
pub mod executive;
pub mod geometry;
pub mod memory;
pub mod msg;
pub mod perception;
pub mod ros;
pub mod sim;
