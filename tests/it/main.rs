//! The integration tests, one module per area, linked into one test binary.
//!
//! One binary instead of one per file: each test binary links the whole crate and its
//! dependencies (hundreds of MB of debug info apiece), so 26 of them cost CI most of its build
//! time and, once, all of its disk. The modules keep the names the files had, so
//! `cargo test --test it ros_dds::` runs what `--test ros_dds` ran.

mod common;

mod arm_cli;
mod bag_faults;
mod bag_msg_roundtrip;
mod bag_python;
mod bag_rosbag2_samples;
mod bag_sync;
mod config_files;
mod eval_cli;
mod executive_tasks;
mod follower_sim;
mod ik_success;
mod memory_e2e;
mod memory_writers;
mod navigate_cli;
mod navigate_ros;
mod perceive_cli;
mod perception_clip_text;
mod perception_image;
mod perception_minilm;
mod perception_model_errors;
mod perception_onnx;
mod planning_cli;
mod planning_config;
mod planning_llm;
mod planning_rules;
mod reloc_matcher;
mod report;
mod ros_dds;
mod run_ros;
mod seven_scenes;
mod sim_change;
mod sim_render;
mod sim_world;
mod synth_bags;
mod xarm6_model;
mod xarm_msgs_roundtrip;
