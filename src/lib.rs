//! dovsg: dynamic open-vocabulary 3D scene graphs for long-term language-guided mobile
//! manipulation (a re-implementation of DovSG, Yan et al., RA-L 2025).
//!
//! Modules mirror the pipeline of `DESIGN.md`: pure algorithm cores (`geometry`, ...) and
//! adapters at the edge. Binaries and scripts use this library through `main.rs`.

pub mod bench;
pub mod config;
pub mod geometry;
