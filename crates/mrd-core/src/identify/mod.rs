//! Identification of the MR damper model from test-rig data (MODEL.md §2, §6).
//!
//! [`mrfo`] is the optimiser (manta ray foraging), generic over a batch objective; [`fit`]
//! maps parameter vectors to damper models and scores them against rig tests; [`rig`] is the
//! richer "true" damper used to synthesise the shipped rig data.

pub mod fit;
pub mod mrfo;
pub mod rig;
