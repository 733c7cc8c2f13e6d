//! Planar angles in an x–z slab (rig 6, double cell): the drained angle of
//! the material left in the upper cell either side of the gate and the
//! poured angle of the heap in the lower cell, each side separately.
//!
//! The surface detection is the one of [`crate::surface`], with line bins
//! along x instead of square cells: every bin spans the same slab depth, so
//! every bin's maximum is taken over the same number of candidates.
//!
//! With the whole depth (`y_range: None`) the profile is the silhouette a
//! side view through the front wall shows, as in the lab photographs; the
//! walls hold material up, so set a `y_range` away from them to measure the
//! slope of the bulk instead.

use serde::{Deserialize, Serialize};

use crate::error::{MeasureError, check_fractions, check_len, check_points, check_positive};
use crate::heap::spread;
use crate::surface::{
    SurfaceConfig, SurfacePoint, connected_body, d43, fit_flank, height_map_1d, reject_outliers,
};
use crate::warning::Warning;

/// Which way a flank descends along x.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Descends {
    /// Surface height falls as x increases.
    TowardsPlusX,
    /// Surface height falls as x decreases.
    TowardsMinusX,
}

/// A box of material in the slab: one chamber of the double cell.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlanarRegion {
    /// Left wall x \[m\].
    pub x_min: f64,
    /// Right wall x \[m\].
    pub x_max: f64,
    /// Lowest sphere-centre z that belongs to the region (the floor) \[m\].
    pub z_min: f64,
    /// Highest sphere-centre z that belongs to the region \[m\].
    pub z_max: f64,
    /// Slab in y \[m\] (e.g. away from the front and back walls); `None`: all y.
    pub y_range: Option<[f64; 2]>,
}

impl PlanarRegion {
    fn contains(&self, p: [f64; 3]) -> bool {
        p[0] >= self.x_min
            && p[0] <= self.x_max
            && p[2] >= self.z_min
            && p[2] <= self.z_max
            && self.y_range.is_none_or(|[a, b]| p[1] >= a && p[1] <= b)
    }

    fn validate(&self, what: &'static str, name: &'static str) -> Result<(), MeasureError> {
        let ok_pair = |a: f64, b: f64| a.is_finite() && b.is_finite() && b > a;
        let y_ok = self.y_range.is_none_or(|[a, b]| ok_pair(a, b));
        if ok_pair(self.x_min, self.x_max) && ok_pair(self.z_min, self.z_max) && y_ok {
            Ok(())
        } else {
            Err(MeasureError::InvalidSetting {
                what,
                name,
                value: self.x_max - self.x_min,
                expected: "finite ranges with x_min < x_max, z_min < z_max (and y_range[0] < y_range[1])",
            })
        }
    }
}

/// One flank: the x range it lies in and the way it descends.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlanarFlank {
    /// One end of the flank's x range \[m\].
    pub x_from: f64,
    /// The other end \[m\].
    pub x_to: f64,
    /// Which way the surface falls.
    pub descends: Descends,
}

/// Settings of the planar measurement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlanarConfig {
    /// Lower end of the flank window as a fraction of the flank height. Default 0.2.
    pub lo_frac: f64,
    /// Upper end of the flank window as a fraction of the flank height. Default 0.8.
    pub hi_frac: f64,
    /// Particle size for the height check \[m\]; `None`: the spheres' D\[4,3\].
    pub particle_size: Option<f64>,
    /// Warn below this flank height in particle sizes. Default 10.
    pub min_height_particles: f64,
    /// Surface detection settings.
    pub surface: SurfaceConfig,
}

impl Default for PlanarConfig {
    fn default() -> Self {
        PlanarConfig {
            lo_frac: 0.2,
            hi_frac: 0.8,
            particle_size: None,
            min_height_particles: 10.0,
            surface: SurfaceConfig::default(),
        }
    }
}

/// The angle of one planar flank.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanarAngle {
    /// Angle atan(|dz/dx|) \[deg\].
    pub angle_deg: f64,
    /// Standard error of the angle from the line fit \[deg\] (a scale of the
    /// fit noise: neighbouring bins are correlated).
    pub angle_se_deg: f64,
    /// Fitted dz/dx [-] (its sign follows the flank's direction).
    pub slope: f64,
    /// R² of the flank line.
    pub r2: f64,
    /// Surface points fitted.
    pub n_points: usize,
    /// x window fitted, ascending \[m\].
    pub x_window: [f64; 2],
    /// x where the fitted line meets the base \[m\].
    pub toe_x: f64,
    /// Flank height: highest surface top in the flank's range above the base \[m\].
    pub height: f64,
    /// Base (floor) level \[m\].
    pub base_z: f64,
    /// Surface points (bins) of the flank's range after outlier rejection.
    pub n_surface_points: usize,
    /// Median-profile outliers dropped.
    pub n_outliers: usize,
    /// Reasons to distrust the result.
    pub warnings: Vec<Warning>,
}

/// The surface of one region, computed once for all its flanks.
struct RegionSurface {
    points: Vec<SurfacePoint>,
    d: f64,
    cell: f64,
    particle_size: f64,
}

fn region_surface(
    what: &'static str,
    positions: &[[f64; 3]],
    radii: &[f64],
    region: &PlanarRegion,
    cfg: &PlanarConfig,
) -> Result<RegionSurface, MeasureError> {
    let candidates: Vec<usize> = (0..positions.len())
        .filter(|&i| region.contains(positions[i]))
        .collect();
    let body = connected_body(positions, radii, &candidates, &cfg.surface);
    if body.kept.is_empty() {
        return Err(MeasureError::Empty {
            what,
            detail: format!(
                "no particles inside the region x in [{}, {}] m, z in [{}, {}] m: the cell emptied or the \
                 rig is mis-sized",
                region.x_min, region.x_max, region.z_min, region.z_max
            ),
        });
    }
    let d = d43(radii, &body.kept);
    let cell = cfg.surface.cell_size.unwrap_or(d);
    let (points, _) = height_map_1d(positions, radii, &body.kept, cell);
    Ok(RegionSurface {
        points,
        d,
        cell,
        particle_size: cfg.particle_size.unwrap_or(d),
    })
}

fn flank_angle(
    s: &RegionSurface,
    base_z: f64,
    flank: &PlanarFlank,
    cfg: &PlanarConfig,
    name: &str,
) -> Result<PlanarAngle, String> {
    let (lo_x, hi_x) = (flank.x_from.min(flank.x_to), flank.x_from.max(flank.x_to));
    let sign = match flank.descends {
        Descends::TowardsPlusX => 1.0,
        Descends::TowardsMinusX => -1.0,
    };
    let pts: Vec<(f64, f64)> = s
        .points
        .iter()
        .filter(|p| p.x >= lo_x && p.x <= hi_x)
        .map(|p| (sign * p.x, p.top))
        .collect();
    let (pts, n_outliers) = reject_outliers(
        &pts,
        cfg.surface.profile_bin_cells * s.cell,
        cfg.surface.outlier_sigmas,
        cfg.surface.outlier_floor * s.d,
    );
    if pts.is_empty() {
        return Err(format!(
            "no surface in x [{:.1}, {:.1}] mm",
            lo_x * 1e3,
            hi_x * 1e3
        ));
    }
    let height = pts.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max) - base_z;
    let f = fit_flank(
        &pts,
        base_z,
        height,
        cfg.lo_frac,
        cfg.hi_frac,
        cfg.surface.min_points,
    )?;
    let mut warnings = Vec::new();
    if height < cfg.min_height_particles * s.particle_size {
        warnings.push(Warning::HeapTooLow {
            height,
            particle_size: s.particle_size,
            min_particles: cfg.min_height_particles,
        });
    }
    // The downhill end of the surface: standing above the window's foot
    // while touching the range end means a wall cut the slope short.
    let last = pts.iter().copied().fold(
        (f64::NEG_INFINITY, 0.0),
        |a, p| if p.0 > a.0 { p } else { a },
    );
    let end_u = if sign > 0.0 { hi_x } else { -lo_x };
    if end_u - last.0 <= s.cell && last.1 - base_z > cfg.lo_frac * height {
        warnings.push(Warning::ReachesBoundary {
            flank: name.to_string(),
            at: sign * end_u,
        });
    }
    let window = [sign * f.u_from, sign * f.u_to];
    Ok(PlanarAngle {
        angle_deg: f.angle_deg(),
        angle_se_deg: f.angle_se_deg(),
        slope: sign * f.slope,
        r2: f.r2,
        n_points: f.n_points,
        x_window: [window[0].min(window[1]), window[0].max(window[1])],
        toe_x: sign * f.toe_u,
        height,
        base_z,
        n_surface_points: pts.len(),
        n_outliers,
        warnings,
    })
}

fn validate(what: &'static str, cfg: &PlanarConfig) -> Result<(), MeasureError> {
    cfg.surface.validate(what)?;
    check_fractions(what, "lo_frac", cfg.lo_frac, "hi_frac", cfg.hi_frac)?;
    if let Some(s) = cfg.particle_size
        && !(s.is_finite() && s > 0.0)
    {
        return Err(MeasureError::InvalidSetting {
            what,
            name: "particle_size",
            value: s,
            expected: "a particle size > 0 [m] (or none)",
        });
    }
    if !(cfg.min_height_particles.is_finite() && cfg.min_height_particles >= 0.0) {
        return Err(MeasureError::InvalidSetting {
            what,
            name: "min_height_particles",
            value: cfg.min_height_particles,
            expected: "a number of particle sizes >= 0",
        });
    }
    Ok(())
}

fn check_particles(
    what: &'static str,
    positions: &[[f64; 3]],
    radii: &[f64],
) -> Result<(), MeasureError> {
    check_len(what, "positions", positions.len(), "radii", radii.len())?;
    check_points(what, "positions", positions)?;
    check_positive(what, "radii", radii, "a finite sphere radius > 0 [m]")
}

/// Angle of one flank of the material in `region`, heights measured from
/// `base_z` (the chamber floor).
pub fn planar_flank_angle(
    positions: &[[f64; 3]],
    radii: &[f64],
    region: &PlanarRegion,
    base_z: f64,
    flank: &PlanarFlank,
    cfg: &PlanarConfig,
) -> Result<PlanarAngle, MeasureError> {
    const WHAT: &str = "planar flank angle";
    check_particles(WHAT, positions, radii)?;
    validate(WHAT, cfg)?;
    region.validate(WHAT, "region")?;
    let s = region_surface(WHAT, positions, radii, region, cfg)?;
    flank_angle(&s, base_z, flank, cfg, "planar")
        .map_err(|detail| MeasureError::NoFlank { what: WHAT, detail })
}

/// Geometry of the double cell for the measurement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DoubleCellLayout {
    /// Gate centre x \[m\].
    pub gate_x: f64,
    /// Gate width along x \[m\].
    pub gate_width: f64,
    /// Upper chamber (z_min at its floor).
    pub upper: PlanarRegion,
    /// Upper chamber floor level \[m\].
    pub upper_floor_z: f64,
    /// Lower chamber (z_min at its floor, z_max below the upper floor).
    pub lower: PlanarRegion,
    /// Lower chamber floor level \[m\].
    pub lower_floor_z: f64,
}

/// Drained and poured angles of the double cell, each side of the gate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DoubleCellAngles {
    /// Material left in the upper cell, left of the gate (falls towards +x).
    pub drained_left: Option<PlanarAngle>,
    /// Material left in the upper cell, right of the gate (falls towards −x).
    pub drained_right: Option<PlanarAngle>,
    /// Heap in the lower cell, left flank (falls towards −x).
    pub poured_left: Option<PlanarAngle>,
    /// Heap in the lower cell, right flank (falls towards +x).
    pub poured_right: Option<PlanarAngle>,
    /// Mean of the drained sides found \[deg\] (the `drained_angle` response).
    pub drained_mean_deg: f64,
    /// Mean of the poured sides found \[deg\] (the `poured_angle` response).
    pub poured_mean_deg: f64,
    /// Left − right drained angle \[deg\] (`None` unless both sides were found).
    pub drained_difference_deg: Option<f64>,
    /// Left − right poured angle \[deg\] (`None` unless both sides were found).
    pub poured_difference_deg: Option<f64>,
    /// x of the lower heap's summit (where its two flanks are split) \[m\].
    pub poured_peak_x: f64,
    /// Reasons to distrust the result (side failures included).
    pub warnings: Vec<Warning>,
}

/// Drained and poured angles of a settled double cell. Errors when neither
/// side of the upper (or of the lower) cell gives an angle.
pub fn double_cell_angles(
    positions: &[[f64; 3]],
    radii: &[f64],
    layout: &DoubleCellLayout,
    cfg: &PlanarConfig,
) -> Result<DoubleCellAngles, MeasureError> {
    const WHAT: &str = "double cell angles";
    check_particles(WHAT, positions, radii)?;
    validate(WHAT, cfg)?;
    layout.upper.validate(WHAT, "upper")?;
    layout.lower.validate(WHAT, "lower")?;
    if !(layout.gate_x.is_finite() && layout.gate_width.is_finite() && layout.gate_width >= 0.0) {
        return Err(MeasureError::InvalidSetting {
            what: WHAT,
            name: "gate_width",
            value: layout.gate_width,
            expected: "a finite gate position and width >= 0 [m]",
        });
    }
    let mut warnings = Vec::new();
    let mut side = |s: &RegionSurface, base: f64, flank: PlanarFlank, name: &str| match flank_angle(
        s, base, &flank, cfg, name,
    ) {
        Ok(a) => {
            warnings.extend(a.warnings.iter().cloned());
            Some(a)
        }
        Err(reason) => {
            warnings.push(Warning::FlankFailed {
                flank: name.to_string(),
                reason,
            });
            None
        }
    };
    let half = 0.5 * layout.gate_width;
    let up = region_surface(WHAT, positions, radii, &layout.upper, cfg)?;
    let drained_left = side(
        &up,
        layout.upper_floor_z,
        PlanarFlank {
            x_from: layout.upper.x_min,
            x_to: layout.gate_x - half,
            descends: Descends::TowardsPlusX,
        },
        "drained left",
    );
    let drained_right = side(
        &up,
        layout.upper_floor_z,
        PlanarFlank {
            x_from: layout.gate_x + half,
            x_to: layout.upper.x_max,
            descends: Descends::TowardsMinusX,
        },
        "drained right",
    );
    let low = region_surface(WHAT, positions, radii, &layout.lower, cfg)?;
    // The summit: centroid of the surface in the top 10 % of the heap, so a
    // single high sphere does not decide where the flanks split.
    let top = low
        .points
        .iter()
        .map(|p| p.top)
        .fold(f64::NEG_INFINITY, f64::max);
    let level = top - 0.1 * (top - layout.lower_floor_z);
    let band: Vec<f64> = low
        .points
        .iter()
        .filter(|p| p.top >= level)
        .map(|p| p.x)
        .collect();
    let peak = band.iter().sum::<f64>() / band.len() as f64;
    let poured_left = side(
        &low,
        layout.lower_floor_z,
        PlanarFlank {
            x_from: layout.lower.x_min,
            x_to: peak,
            descends: Descends::TowardsMinusX,
        },
        "poured left",
    );
    let poured_right = side(
        &low,
        layout.lower_floor_z,
        PlanarFlank {
            x_from: peak,
            x_to: layout.lower.x_max,
            descends: Descends::TowardsPlusX,
        },
        "poured right",
    );
    let summarise = |a: &Option<PlanarAngle>, b: &Option<PlanarAngle>, which: &str| {
        let v: Vec<f64> = [a, b]
            .iter()
            .filter_map(|s| s.as_ref().map(|s| s.angle_deg))
            .collect();
        if v.is_empty() {
            return Err(MeasureError::NoFlank {
                what: WHAT,
                detail: format!(
                    "neither side of the {which} material gave a flank; see the warnings of each side"
                ),
            });
        }
        let diff = match (a, b) {
            (Some(a), Some(b)) => Some(a.angle_deg - b.angle_deg),
            _ => None,
        };
        Ok((spread(&v).0, diff))
    };
    let (drained_mean_deg, drained_difference_deg) =
        summarise(&drained_left, &drained_right, "drained (upper cell)")
            .map_err(|e| with_warnings(e, &warnings))?;
    let (poured_mean_deg, poured_difference_deg) =
        summarise(&poured_left, &poured_right, "poured (lower cell)")
            .map_err(|e| with_warnings(e, &warnings))?;
    Ok(DoubleCellAngles {
        drained_left,
        drained_right,
        poured_left,
        poured_right,
        drained_mean_deg,
        poured_mean_deg,
        drained_difference_deg,
        poured_difference_deg,
        poured_peak_x: peak,
        warnings,
    })
}

/// Put the side failures into a NoFlank error, so the error alone explains.
fn with_warnings(e: MeasureError, warnings: &[Warning]) -> MeasureError {
    match e {
        MeasureError::NoFlank { what, detail } => {
            let w: Vec<String> = warnings.iter().map(|w| w.to_string()).collect();
            MeasureError::NoFlank {
                what,
                detail: format!("{detail}: {}", w.join("; ")),
            }
        }
        other => other,
    }
}
