//! Dense warm-started active-set QP solver (issue 3).
