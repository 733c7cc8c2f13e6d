//! The crate's error type.

use thiserror::Error;

/// Everything that can go wrong in a fit, an inverse solve or an
/// uncertainty propagation. Messages say what was wrong and what to do.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FitError {
    /// `x` and `y` (or the design points and responses) differ in length.
    #[error("{what}: {x_len} x values but {y_len} y values; give one response per design point")]
    LengthMismatch {
        /// Which fit was being made.
        what: &'static str,
        /// Number of x values (design points).
        x_len: usize,
        /// Number of y values (responses).
        y_len: usize,
    },
    /// Fewer points than coefficients.
    #[error(
        "{what}: {n} points cannot determine {needed} coefficients; run at least {needed} design \
         points (more than {needed} to get an uncertainty estimate) or lower the fit order"
    )]
    TooFewPoints {
        /// Which fit was being made.
        what: &'static str,
        /// Points given.
        n: usize,
        /// Coefficients to determine.
        needed: usize,
    },
    /// A NaN or infinity in the input.
    #[error(
        "{what}: {field}[{index}] is {value}, not a finite number; a failed simulation or an \
         unreadable lab value must be fixed or removed before fitting"
    )]
    NonFinite {
        /// Which fit or solve was being made.
        what: &'static str,
        /// Which input ("x", "y", "target", ...).
        field: &'static str,
        /// Position in that input.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// The design matrix has (numerically) dependent columns.
    #[error(
        "{what}: the design is singular (singular-value ratio {ratio:.3e}); the design points do \
         not vary enough to separate the terms: use distinct x values spread over the range \
         (at least order+1 distinct values, or a design that varies both variables)"
    )]
    SingularDesign {
        /// Which fit was being made.
        what: &'static str,
        /// Smallest / largest singular value of the column-scaled design.
        ratio: f64,
    },
    /// The range [lo, hi] given to a solve is empty or not finite.
    #[error("invalid range [{lo}, {hi}]: need finite lo < hi")]
    InvalidRange {
        /// Lower end.
        lo: f64,
        /// Upper end.
        hi: f64,
    },
    /// The solve range reaches beyond the fitted design range.
    #[error(
        "solve range [{lo}, {hi}] reaches beyond the design range [{x_min}, {x_max}] that the fit \
         was made on; a fit is valid only between its design points: solve inside the design \
         range or add design points that cover the range"
    )]
    RangeBeyondDesign {
        /// Lower end of the requested range.
        lo: f64,
        /// Upper end of the requested range.
        hi: f64,
        /// Smallest design value.
        x_min: f64,
        /// Largest design value.
        x_max: f64,
    },
    /// The target response is not produced by any x in the design range.
    #[error(
        "target {target} lies outside the response range [{response_min}, {response_max}] \
         predicted over the design range [{lo}, {hi}]; widen the design so that it brackets the \
         target (results are never extrapolated)"
    )]
    TargetOutsideRange {
        /// The target response.
        target: f64,
        /// Smallest predicted response over [lo, hi].
        response_min: f64,
        /// Largest predicted response over [lo, hi].
        response_max: f64,
        /// Lower end of the design range.
        lo: f64,
        /// Upper end of the design range.
        hi: f64,
    },
    /// A quadratic fit reaches the target twice inside the range.
    #[error(
        "target {target} is reached twice inside [{lo}, {hi}] (x = {x1} and x = {x2}) because the \
         quadratic fit turns over at x = {turning_point}; the response is not monotone over the \
         design: narrow the design range to one side of the turning point or use a first-order fit"
    )]
    TwoRoots {
        /// The target response.
        target: f64,
        /// Smaller root.
        x1: f64,
        /// Larger root.
        x2: f64,
        /// Stationary point of the quadratic.
        turning_point: f64,
        /// Lower end of the range.
        lo: f64,
        /// Upper end of the range.
        hi: f64,
    },
    /// Inverse solve asked of a fit order this crate does not invert.
    #[error(
        "inverse solve supports polynomial orders 1 and 2, got order {order}; refit with order 1 or 2"
    )]
    UnsupportedOrder {
        /// The fit order.
        order: usize,
    },
    /// The two-response solve only finds points on the box boundary.
    #[error(
        "targets not reachable inside the design box; widen the design (best point on the box \
         edge x = [{x0}, {x1}] still misses the targets by a residual of {residual:.4} after \
         {iterations} iterations)"
    )]
    PairNotReachable {
        /// Best point found (on the boundary), first variable.
        x0: f64,
        /// Best point found (on the boundary), second variable.
        x1: f64,
        /// Euclidean norm of (response − target) at that point.
        residual: f64,
        /// Iterations used.
        iterations: usize,
    },
    /// The two-response solve did not converge inside the box.
    #[error(
        "the two-response solve did not converge after {iterations} iterations (residual \
         {residual:.4} at [{x0}, {x1}], more than the fits' noise allows for a compromise); the \
         surfaces may be nearly flat or their target contours nearly parallel: check the \
         identifiability report and the design"
    )]
    PairNotConverged {
        /// Last iterate, first variable.
        x0: f64,
        /// Last iterate, second variable.
        x1: f64,
        /// Euclidean norm of (response − target).
        residual: f64,
        /// Iterations used.
        iterations: usize,
    },
    /// The pair's solve box reaches beyond the design of a surface.
    #[error(
        "solve box [{lo}, {hi}] for variable x{variable} reaches beyond the design range \
         [{x_min}, {x_max}] of the fitted surfaces; a surface is valid only between its design \
         points: solve inside the design or extend the design"
    )]
    BoxBeyondDesign {
        /// 1 or 2.
        variable: usize,
        /// Lower end of the box.
        lo: f64,
        /// Upper end of the box.
        hi: f64,
        /// Smallest design value of that variable (over both surfaces).
        x_min: f64,
        /// Largest design value of that variable (over both surfaces).
        x_max: f64,
    },
    /// The fit's slope vanishes at the solution, so it does not determine x.
    #[error(
        "the fit is flat at the solution x = {x} (the target equals the fit's extremum), so the \
         response does not determine the parameter there: narrow the design to one side of the \
         turning point or use a first-order fit"
    )]
    FlatAtSolution {
        /// The solution.
        x: f64,
    },
    /// Too few Monte Carlo draws produced a solution to estimate anything.
    #[error(
        "{what}: only {succeeded} of {draws} Monte Carlo draws had a solution inside the design \
         range, too few for an uncertainty; the target is barely reachable: widen the design"
    )]
    MonteCarloFailed {
        /// The procedure.
        what: &'static str,
        /// Draws that had a solution.
        succeeded: usize,
        /// Draws made.
        draws: usize,
    },
    /// No residual degrees of freedom, so no uncertainty can be estimated.
    #[error(
        "{what}: the fit has no residual degrees of freedom (n = {n} points for {p} coefficients), \
         so its uncertainty is unknown; run more design points than coefficients or replicate points"
    )]
    NoResidualDof {
        /// What needed the uncertainty.
        what: &'static str,
        /// Number of points.
        n: usize,
        /// Number of coefficients.
        p: usize,
    },
    /// A standard deviation or count argument is invalid.
    #[error("{what}: {field} = {value} is invalid; {expected}")]
    InvalidArgument {
        /// The function called.
        what: &'static str,
        /// The argument name.
        field: &'static str,
        /// Its value (as f64; counts are converted).
        value: f64,
        /// What is expected instead.
        expected: &'static str,
    },
}
