//! Versions of the application's own node computations. Each is a static
//! input of its node kind's key (`expand` puts it there), so bumping one
//! recomputes exactly the nodes whose code changed. They live apart from
//! the code they version (`fitnode`, `eval`) so that the expansion, which
//! keys the nodes, depends on no evaluator code.

/// Bump when fit-node computations change their results (3: the pure
/// error replaces the residual error in the uncertainty; precision goals;
/// 4: unidentifiable and out-of-reach stop reasons, pair sensitivities
/// "unbounded" when parallel contours are not excluded; 5: the output is
/// written through `outputs::FitOutput`, the same values in a typed
/// form, so entries of the untyped writer are recomputed, not half-read).
pub const FIT_NODE_VERSION: u32 = 5;

/// Bump when round planners change their choices (2: the unidentifiable
/// and out-of-reach stop rules; 3: written through
/// `outputs::RoundDecision`).
pub const ROUND_NODE_VERSION: u32 = 3;
