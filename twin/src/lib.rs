//! `twin`: the library of the lifelong spatio-temporal exploration digital twin.
//!
//! - [`kernel`]: simulated time.
//! - [`keys`]: `InvalidKey`, a config key's refused value and why.
//! - [`map`]: the 4D map (FreMEn cells in a 3D grid), ray casting, information gain, storage.
//! - [`world`]: the office: its geometry, its objects' states over time, ground truth, the depth sensor.
//! - [`robot`]: navigation, docking, the battery.
//! - [`experiment`]: the configuration of a run and the discrete-event runner.
//! - [`explore`]: the reachability map, the planner, the scheduler, 2-opt.
//! - [`campaign`]: campaigns: a base config and axes expanded into runs, their completeness, their aggregate.
//! - [`replay`]: recorded runs and ROS 2 bags replayed into maps, with typed results and the recording header.
//! - [`inputs`]: every reader of untrusted bytes behind one entry point, for the fuzz targets and their regression tests.
//! - [`series`]: binary time series read from text, for `twin fremen eval`.
//! - [`demo`]: the built-in demonstration scene and its synthetic depth sweeps.

pub mod campaign;
pub mod demo;
pub mod experiment;
pub mod explore;
pub mod host;
pub mod inputs;
pub mod kernel;
pub mod keys;
pub mod lru;
pub mod map;
pub(crate) mod plain;
pub mod replay;
pub mod robot;
pub mod series;
pub mod world;
