//! What the dynamic filter reports when it cannot run.

use crate::multibody::hrp2::NominalPostureError;
use crate::multibody::ik::IkError;
use thiserror::Error;

#[derive(Debug, Error, PartialEq)]
pub enum FilterError {
    #[error("discrete Riccati equation did not converge in {0} iterations")]
    Riccati(usize),
    #[error("reference has {0} samples; the filter needs at least 3")]
    TooShort(usize),
    #[error("initial posture has {got} entries, the model's nq is {nq}")]
    Posture { got: usize, nq: usize },
    #[error("no initial posture given and no nominal posture: {0}")]
    Nominal(#[from] NominalPostureError),
    #[error(transparent)]
    Ik(#[from] IkError),
}
