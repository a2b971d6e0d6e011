//! The dynamic filter of Sec. IV: the plan sampled over the next step ([`plan_reference`]),
//! whole-body IK and RNEA for the multi-body ZMP and the preview controller on its error
//! ([`dynamic`], [`preview`]), run on every NMPC iteration ([`online`]). See
//! `docs/dynamic_filter.md`.

pub mod dynamic;
pub mod error;
pub mod online;
pub mod plan_reference;
pub mod preview;
pub mod walk;

pub use dynamic::{
    difference, differentiate, zmp_error, Continuation, DynamicFilter, FilterOutput, FilterSettings, IkFailure,
    ReferenceSample, ZmpErrorStats,
};
pub use error::FilterError;
pub use preview::{PreviewController, PreviewState, PreviewTail};
