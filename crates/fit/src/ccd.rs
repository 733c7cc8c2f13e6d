//! Central composite designs in two variables.

/// Axial distance of a rotatable two-factor central composite design, √2:
/// it puts the axial points on the circle through the factorial corners,
/// so the prediction variance depends only on the distance from the centre.
pub const CCD_ALPHA: f64 = std::f64::consts::SQRT_2;

/// The 9-point central composite design whose factorial (±1) levels are
/// `lower` and `upper` (`docs/campaign.md`, "Central composite design"):
/// centre c = (lower + upper)/2, half-range h = (upper − lower)/2, coded
/// levels {−√2, −1, 0, 1, √2}
/// mapped to c + level·h; the 4 corners (±1, ±1), the 4 axial points
/// (±√2, 0), (0, ±√2) and the centre.
///
/// `round_decimals: Some(d)` rounds every coordinate to `d` decimals (half
/// away from zero), as a campaign would write them. With 0.30 / 0.90 and
/// `Some(2)` the axial levels are 0.18 and 1.02. The dissertation *printed*
/// 1.00 for the upper axial level (a typo or a deliberate clip, it does not
/// say); the iron-ore campaign therefore lists the dissertation's exact
/// points explicitly instead of generating them, and this function
/// reproduces the design rule, not the misprint.
///
/// Points are sorted by x1, then x2 (the order the dissertation lists them in),
/// so the design is deterministic and independent of how it was generated.
pub fn central_composite(
    lower: [f64; 2],
    upper: [f64; 2],
    round_decimals: Option<u32>,
) -> Vec<[f64; 2]> {
    let coded: [[f64; 2]; 9] = [
        [-1.0, -1.0],
        [1.0, -1.0],
        [-1.0, 1.0],
        [1.0, 1.0],
        [-CCD_ALPHA, 0.0],
        [CCD_ALPHA, 0.0],
        [0.0, -CCD_ALPHA],
        [0.0, CCD_ALPHA],
        [0.0, 0.0],
    ];
    let round = |v: f64| match round_decimals {
        Some(d) => {
            let f = 10f64.powi(d as i32);
            (v * f).round() / f
        }
        None => v,
    };
    let mut pts: Vec<[f64; 2]> = coded
        .iter()
        .map(|c| {
            let mut p = [0.0; 2];
            for k in 0..2 {
                let centre = 0.5 * (lower[k] + upper[k]);
                let half = 0.5 * (upper[k] - lower[k]);
                p[k] = round(centre + c[k] * half);
            }
            p
        })
        .collect();
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    pts
}
