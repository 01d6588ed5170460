//! A loaded weights file of either version: v1 (f32, int8 or int16 layers, the boxed
//! [`Policy`]) or v2 (integer-only, the zero-copy [`IntPolicy`]), behind one interface.

use super::CliError;
use crate::controller::Decide;
use crate::int_policy::{IntController, IntPolicy, IntScratch};
use crate::weights::{file_version, Policy};
use crate::PolicyController;
use std::boxed::Box;
use std::format;
use std::string::{String, ToString};
use std::vec;
use std::vec::Vec;

/// A parsed weights file.
pub enum Model<'b> {
    /// Format v1.
    V1(Box<Policy>),
    /// Format v2 (borrows the file's bytes).
    V2(Box<IntPolicy<'b>>),
}

impl<'b> Model<'b> {
    /// Parses `bytes` (read from `path`) by their version.
    pub fn load(bytes: &'b [u8], path: &std::path::Path) -> Result<Self, CliError> {
        let refused =
            |e: crate::WeightsError| CliError::BadWeights(format!("{}: weights file refused: {e}", path.display()));
        if file_version(bytes) == Some(crate::int_policy::INT_FORMAT_VERSION) {
            return IntPolicy::parse(bytes).map(|p| Model::V2(Box::new(p))).map_err(refused);
        }
        let mut policy = Box::new(Policy::new());
        policy.load(bytes).map_err(refused)?;
        Ok(Model::V1(policy))
    }

    /// Uses `kernel` for a v2 file's layers (a v1 file has one f32 path).
    pub fn set_kernel(&mut self, kernel: crate::int_kernels::Kernel) {
        if let Model::V2(p) = self {
            p.set_kernel(kernel);
        }
    }

    /// What computes the layers on this CPU: the f32 pass's instruction set (v1), or the v2
    /// integer kernel.
    pub fn kernel_name(&self) -> &'static str {
        match self {
            Model::V1(_) => crate::inference::f32_kernel_name(),
            Model::V2(p) => p.kernel().effective().name(),
        }
    }

    /// A fresh controller.
    pub fn controller(&self) -> Box<dyn Decide + '_> {
        match self {
            Model::V1(p) => Box::new(PolicyController::new(p)),
            Model::V2(p) => Box::new(IntController::new(p)),
        }
    }

    /// Format version.
    pub fn version(&self) -> u16 {
        match self {
            Model::V1(_) => crate::weights::FORMAT_VERSION,
            Model::V2(_) => crate::int_policy::INT_FORMAT_VERSION,
        }
    }

    /// Observation components.
    pub fn n_inputs(&self) -> usize {
        match self {
            Model::V1(p) => p.n_inputs(),
            Model::V2(p) => p.n_inputs(),
        }
    }
    /// Control period, s.
    pub fn control_period_s(&self) -> f64 {
        match self {
            Model::V1(p) => p.control_period_s(),
            Model::V2(p) => p.control_period_s(),
        }
    }
    /// Divisors of the raw observation.
    pub fn obs_scale(&self) -> &[f64] {
        match self {
            Model::V1(p) => p.obs_scale(),
            Model::V2(p) => p.obs_scale(),
        }
    }
    /// Sensor limits.
    pub fn obs_limit(&self) -> &[f64] {
        match self {
            Model::V1(p) => p.obs_limit(),
            Model::V2(p) => p.obs_limit(),
        }
    }
    /// Levels, A.
    pub fn levels_a(&self) -> &[f64] {
        match self {
            Model::V1(p) => p.levels_a(),
            Model::V2(p) => p.levels_a(),
        }
    }
    /// `(n_in, n_out)` of every layer.
    fn dims(&self) -> Vec<(usize, usize)> {
        match self {
            Model::V1(p) => p.layers().iter().map(|l| (l.n_in, l.n_out)).collect(),
            Model::V2(p) => p.layers().iter().map(|l| (l.n_in, l.n_out)).collect(),
        }
    }
    /// `4-64-64-64-7`.
    pub fn layer_shape(&self) -> String {
        let mut dims = std::vec![self.n_inputs().to_string()];
        dims.extend(self.dims().iter().map(|(_, o)| o.to_string()));
        dims.join("-")
    }
    /// `f32`, `int8`, `int16+int8`, or `int8q` (v2).
    pub fn weight_types(&self) -> String {
        match self {
            Model::V1(p) => {
                let mut names: Vec<&str> = p.layers().iter().map(|l| l.weight_type.name()).collect();
                names.dedup();
                names.join("+")
            }
            Model::V2(_) => "int8q".into(),
        }
    }
    /// Multiply-adds per decision.
    pub fn multiply_adds(&self) -> usize {
        self.dims().iter().map(|(i, o)| i * o).sum()
    }
    /// RAM of the loaded policy and one controller beyond the file's bytes: the storage the
    /// runner holds (the v1 [`Policy`] copies the weights into fixed-capacity storage; v2 reads
    /// the file in place).
    pub fn ram_bytes_beyond_file(&self) -> usize {
        match self {
            Model::V1(_) => core::mem::size_of::<Policy>() + core::mem::size_of::<PolicyController<'_>>(),
            Model::V2(_) => core::mem::size_of::<IntPolicy<'_>>() + core::mem::size_of::<IntController<'_, '_>>(),
        }
    }
    /// The same for a build whose storage is sized for this network (`Policy::<{
    /// weight_slots(..) }>`, const generics; v2 as [`Model::ram_bytes_beyond_file`]).
    pub fn ram_bytes_sized_build(&self) -> usize {
        match self {
            Model::V1(p) => {
                let mut sizes = vec![p.n_inputs()];
                sizes.extend(p.layers().iter().map(|l| l.n_out));
                core::mem::size_of::<Policy<0>>()
                    + core::mem::size_of::<f32>() * crate::weights::weight_slots(&sizes)
                    + core::mem::size_of::<PolicyController<'_>>()
            }
            Model::V2(_) => self.ram_bytes_beyond_file(),
        }
    }
    /// The const data (weights and tables) of the C generated for a v2 file, on a 32-bit
    /// target ([`crate::emit_c::c_const_bytes`]); `None` for v1, which has no C export.
    pub fn c_const_bytes(&self) -> Option<usize> {
        match self {
            Model::V1(_) => None,
            Model::V2(p) => Some(crate::emit_c::c_const_bytes(p)),
        }
    }
    /// Of which the per-decision working memory (activation buffers).
    pub fn scratch_bytes(&self) -> usize {
        match self {
            Model::V1(_) => core::mem::size_of::<crate::Scratch>(),
            Model::V2(_) => core::mem::size_of::<IntScratch>(),
        }
    }
}
