//! Demonstrations: validated transition sets, the paper's imbalanced unlabeled
//! plus small labeled split, and their `.npz` file format.

pub mod build;
pub mod demo;
pub mod npz;

pub use build::{collect_expert, imbalance_factors, DemoConfig};
pub use demo::{DemoSet, Split, Transitions};
