//! Warnings every command that plans prints the same way.

use demflow_core::Plan;

/// One warning per damaged cache object a plan met (their data was not used).
pub(crate) fn warn_corrupt(plan: &Plan) {
    for c in &plan.corrupt {
        eprintln!(
            "warning: {c}; not used (the next `demflow run` quarantines it and computes what it held again)"
        );
    }
}
