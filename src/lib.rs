//! dovsg: dynamic open-vocabulary 3D scene graphs for long-term language-guided mobile
//! manipulation (a re-implementation of DovSG, Yan et al., RA-L 2025).
//!
//! Modules mirror the pipeline of `DESIGN.md`: pure algorithm cores (`geometry`, `memory`,
//! `navigation`, `manipulation`, `planning::grounding`)
//! and adapters at the edge (`bag`, `ros`, `robot` (hardware behind traits), `perception` backends, `store`, `sim`). Frames
//! enter through `input`; `jobs` holds the work of each CLI command, `executive` the daemon's task
//! loop, `eval` the evaluation harness and `report` the pictures of a memory for people. The binary (`main.rs`) only parses the command line and calls into `jobs`.

pub mod bag;
pub mod bench;
pub mod config;
pub mod eval;
pub mod executive;
pub mod geometry;
pub mod input;
pub mod jobs;
pub mod manipulation;
pub mod memory;
pub mod msg;
pub mod navigation;
pub mod perception;
pub mod planning;
pub mod reloc;
pub mod report;
pub mod robot;
pub mod ros;
pub mod sim;
pub mod store;
