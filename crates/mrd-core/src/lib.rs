#![cfg_attr(not(feature = "std"), no_std)]
#![deny(missing_docs)]
#![forbid(unsafe_code)]
#![doc = include_str!("../README.md")]

pub mod causal_bound;
pub mod closed_loop;
pub mod comfort;
pub mod control;
pub mod damper;
pub mod env;
pub mod error;
pub mod identify;
pub mod integrate;
pub mod lqr;
pub mod metrics;
pub mod preview;
pub mod quarter_car;
pub mod ride_quality;
pub mod rng;
pub mod road;
pub mod road_holding;
pub mod rollout;
pub mod simulation;

pub use error::{Diverged, ParamError, ParamErrorKind};
