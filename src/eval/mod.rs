//! Evaluation against synthetic ground truth: the harness that synthesises homes, builds and
//! updates their memory through the jobs, and the scoring (Table I: SCDA, SGA, object precision
//! and recall; Table II: long-term tasks through the daemon's loop, `tasks`). It sits above
//! both `sim` and `memory`, so neither knows the other.

pub mod grasp;
pub mod harness;
pub mod locate;
pub mod navigation;
pub mod score;
pub mod tasks;
