//! Deterministic, allocation-free controller loop for exported policies.
//!
//! Placeholder: the weights format, inference and log replay arrive with the deployment issue.
//! The crate exists now so that the workspace layout is final.
#![cfg_attr(not(test), no_std)]
#![deny(missing_docs)]

/// Version of the weights format this runner will read.
pub const WEIGHTS_FORMAT_VERSION: u32 = 0;
