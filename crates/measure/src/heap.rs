//! Angle of repose of an axisymmetric heap on a pedestal (rigs 4 and 5:
//! full pipe and split pipe), measured per azimuthal sector from the heap's
//! free surface (see [`crate::surface`] for the surface detection).

use serde::{Deserialize, Serialize};

use crate::error::{MeasureError, check_fractions, check_len, check_points, check_positive};
use crate::surface::{SurfaceConfig, connected_body, d43, fit_flank, height_map_2d, outlier_mask};
use crate::warning::Warning;

/// How the heap's axis is found.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeapCentre {
    /// A known axis (x, y) \[m\], e.g. the lifted pipe's axis.
    Given([f64; 2]),
    /// The centroid of the surface points in the highest `fraction` of the
    /// heap height (the summit region), robust to a lopsided base. Found
    /// twice: from all surface points, then again without the
    /// median-profile outliers found around the first estimate.
    TopBand(f64),
    /// The volume centroid of all heap spheres.
    Centroid,
}

/// A circular pedestal the heap stands on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pedestal {
    /// Pedestal centre (x, y) \[m\].
    pub centre: [f64; 2],
    /// Pedestal radius \[m\] (115 mm for the 230 mm pedestal of rig 3).
    pub radius: f64,
}

/// Settings of the heap angle measurement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HeapConfig {
    /// Heap axis. Default: the summit region's centroid, `TopBand(0.2)`.
    pub centre: HeapCentre,
    /// Base (pedestal top) z \[m\]; spheres with their centre below it have
    /// fallen off and are ignored. `None`: the lowest sphere bottom of the heap.
    pub base_z: Option<f64>,
    /// The pedestal, for the "reaches the edge" warning.
    pub pedestal: Option<Pedestal>,
    /// Number of equal azimuthal sectors, sector k spanning
    /// [k, k+1)·360°/n from the +x axis. Default 8.
    pub sectors: usize,
    /// Lower end of the flank window as a fraction of the heap height. Default 0.2.
    pub lo_frac: f64,
    /// Upper end of the flank window as a fraction of the heap height. Default 0.8.
    pub hi_frac: f64,
    /// Particle size for the height check \[m\]; `None`: the spheres' D\[4,3\].
    /// For clumps pass the clump length (4 mm for the iron-ore clump).
    pub particle_size: Option<f64>,
    /// Warn below this heap height in particle sizes. Default 10 (`docs/rigs.md`, "Full pipe angle of repose").
    pub min_height_particles: f64,
    /// Warn above this standard deviation of the sector angles \[deg\]. Default 2.5.
    pub max_sector_std_deg: f64,
    /// Surface detection settings.
    pub surface: SurfaceConfig,
}

impl Default for HeapConfig {
    fn default() -> Self {
        HeapConfig {
            centre: HeapCentre::TopBand(0.2),
            base_z: None,
            pedestal: None,
            sectors: 8,
            lo_frac: 0.2,
            hi_frac: 0.8,
            particle_size: None,
            min_height_particles: 10.0,
            max_sector_std_deg: 2.5,
            surface: SurfaceConfig::default(),
        }
    }
}

/// The flank line of one sector: z = intercept + slope · r.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SectorFit {
    /// Standard error of the angle from the line fit \[deg\] (a scale of the
    /// fit noise: neighbouring cells are correlated).
    pub angle_se_deg: f64,
    /// Fitted dz/dr [-].
    pub slope: f64,
    /// Fitted height at r = 0 \[m\].
    pub intercept: f64,
    /// R² of the flank line.
    pub r2: f64,
    /// Surface points fitted.
    pub n_points: usize,
    /// Radial window fitted, [from, to] \[m\].
    pub radius_window: [f64; 2],
    /// Radius where the fitted line meets the base \[m\].
    pub toe_radius: f64,
}

/// The measurement of one azimuthal sector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SectorAngle {
    /// Sector index, counted anticlockwise from +x.
    pub index: usize,
    /// Sector start azimuth \[deg\].
    pub from_deg: f64,
    /// Sector end azimuth \[deg\].
    pub to_deg: f64,
    /// Angle of repose atan(−slope) \[deg\]; `None` when no flank was found
    /// (see `failure`).
    pub angle_deg: Option<f64>,
    /// The flank line, when one was found.
    pub fit: Option<SectorFit>,
    /// Outermost surface point of the sector (the heap's extent) \[m\].
    pub extent: f64,
    /// Surface points of the sector dropped as median-profile outliers.
    pub n_outliers: usize,
    /// Why no angle was found, if none was.
    pub failure: Option<String>,
}

/// The measured angle of repose of a heap.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeapAngle {
    /// Mean of the sector angles \[deg\] (the response).
    pub mean_deg: f64,
    /// Sample standard deviation of the sector angles \[deg\] (0 for one sector).
    pub std_deg: f64,
    /// Smallest sector angle \[deg\].
    pub min_deg: f64,
    /// Largest sector angle \[deg\].
    pub max_deg: f64,
    /// Per-sector fits, failed sectors included.
    pub sectors: Vec<SectorAngle>,
    /// Sectors that gave an angle.
    pub n_valid_sectors: usize,
    /// Heap axis used (x, y) \[m\].
    pub centre: [f64; 2],
    /// Base level \[m\].
    pub base_z: f64,
    /// Heap height: highest surface top above the base \[m\].
    pub heap_height: f64,
    /// Median sector extent (heap base radius) \[m\].
    pub base_radius: f64,
    /// Particle size used for the height check \[m\].
    pub particle_size: f64,
    /// Height-map cell size used \[m\].
    pub cell_size: f64,
    /// Heap height in particle sizes.
    pub height_in_particles: f64,
    /// Spheres given.
    pub n_spheres: usize,
    /// Spheres in the heap body (after stray rejection).
    pub n_heap_spheres: usize,
    /// Spheres rejected (strays and spheres below the base).
    pub n_rejected_spheres: usize,
    /// Connected components found among the spheres above the base.
    pub n_components: usize,
    /// Surface points (height-map cells) after the isolated-bin filter.
    pub n_surface_points: usize,
    /// Isolated cells dropped.
    pub n_isolated_cells: usize,
    /// Median-profile outliers dropped, all sectors.
    pub n_outliers: usize,
    /// Reasons to distrust the result.
    pub warnings: Vec<Warning>,
}

const WHAT: &str = "angle of repose";

/// Surface points split into sectors after the outlier step.
struct Sectored {
    /// Kept (r, top) points per sector.
    sectors: Vec<Vec<(f64, f64)>>,
    /// Outliers dropped per sector.
    dropped: Vec<usize>,
    /// Per surface point: kept.
    keep: Vec<bool>,
}

fn validate(cfg: &HeapConfig) -> Result<(), MeasureError> {
    let bad = |name: &'static str, value: f64, expected: &'static str| {
        Err(MeasureError::InvalidSetting {
            what: WHAT,
            name,
            value,
            expected,
        })
    };
    cfg.surface.validate(WHAT)?;
    check_fractions(WHAT, "lo_frac", cfg.lo_frac, "hi_frac", cfg.hi_frac)?;
    if cfg.sectors == 0 || cfg.sectors > 360 {
        return bad("sectors", cfg.sectors as f64, "between 1 and 360 sectors");
    }
    match cfg.centre {
        HeapCentre::Given(c) if !(c[0].is_finite() && c[1].is_finite()) => {
            return bad(
                "centre",
                if c[0].is_finite() { c[1] } else { c[0] },
                "finite (x, y) [m]",
            );
        }
        HeapCentre::TopBand(f) if !(f.is_finite() && f > 0.0 && f <= 1.0) => {
            return bad(
                "centre.top_band",
                f,
                "a fraction of the heap height in (0, 1]",
            );
        }
        _ => {}
    }
    if let Some(b) = cfg.base_z
        && !b.is_finite()
    {
        return bad("base_z", b, "a finite base level [m] (or none)");
    }
    if let Some(p) = cfg.pedestal
        && !(p.radius.is_finite() && p.radius > 0.0 && p.centre.iter().all(|c| c.is_finite()))
    {
        return bad(
            "pedestal.radius",
            p.radius,
            "a finite radius > 0 and a finite centre [m]",
        );
    }
    if let Some(s) = cfg.particle_size
        && !(s.is_finite() && s > 0.0)
    {
        return bad("particle_size", s, "a particle size > 0 [m] (or none)");
    }
    if !(cfg.min_height_particles.is_finite() && cfg.min_height_particles >= 0.0) {
        return bad(
            "min_height_particles",
            cfg.min_height_particles,
            "a number of particle sizes >= 0",
        );
    }
    if !(cfg.max_sector_std_deg.is_finite() && cfg.max_sector_std_deg > 0.0) {
        return bad(
            "max_sector_std_deg",
            cfg.max_sector_std_deg,
            "an angle > 0 [deg]",
        );
    }
    Ok(())
}

/// Sample mean, standard deviation, minimum and maximum.
pub(crate) fn spread(v: &[f64]) -> (f64, f64, f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let std = if v.len() > 1 {
        (v.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    let min = v.iter().copied().fold(f64::INFINITY, f64::min);
    let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (mean, std, min, max)
}

/// Angle of repose of a heap from the positions and radii of its spheres
/// (all spheres of the run; strays are rejected here).
///
/// Errors when nothing heap-like is left (no spheres, all below the base, or
/// no sector with a fittable flank); a measurable but doubtful heap gives a
/// result with [`Warning`]s instead.
pub fn repose_angle(
    positions: &[[f64; 3]],
    radii: &[f64],
    cfg: &HeapConfig,
) -> Result<HeapAngle, MeasureError> {
    check_len(WHAT, "positions", positions.len(), "radii", radii.len())?;
    check_points(WHAT, "positions", positions)?;
    check_positive(WHAT, "radii", radii, "a finite sphere radius > 0 [m]")?;
    validate(cfg)?;
    let no_heap = |why: &str| MeasureError::Empty {
        what: WHAT,
        detail: format!(
            "no particles inside the heap region ({why}): the heap collapsed or the rig is mis-sized"
        ),
    };
    let candidates: Vec<usize> = match cfg.base_z {
        Some(b) => (0..positions.len())
            .filter(|&i| positions[i][2] >= b)
            .collect(),
        None => (0..positions.len()).collect(),
    };
    if candidates.is_empty() {
        return Err(no_heap(&format!(
            "{} spheres given, none above the base",
            positions.len()
        )));
    }
    let body = connected_body(positions, radii, &candidates, &cfg.surface);
    let n_components = body.n_components;
    let kept = body.kept;
    let d = d43(radii, &kept);
    let cell = cfg.surface.cell_size.unwrap_or(d);
    let particle_size = cfg.particle_size.unwrap_or(d);
    let base = cfg.base_z.unwrap_or_else(|| {
        kept.iter()
            .map(|&i| positions[i][2] - radii[i])
            .fold(f64::INFINITY, f64::min)
    });
    let (points, n_isolated) = height_map_2d(positions, radii, &kept, cell);
    if points.len() < cfg.surface.min_points {
        return Err(no_heap(&format!(
            "only {} surface cells of {:.2} mm",
            points.len(),
            cell * 1e3
        )));
    }
    let summit = |keep: &[bool], f: f64| -> [f64; 2] {
        let top = points
            .iter()
            .zip(keep)
            .filter(|(_, k)| **k)
            .map(|(p, _)| p.top)
            .fold(f64::NEG_INFINITY, f64::max);
        let level = top - f * (top - base);
        let band: Vec<_> = points
            .iter()
            .zip(keep)
            .filter(|(p, k)| **k && p.top >= level)
            .map(|(p, _)| p)
            .collect();
        let n = band.len() as f64;
        [
            band.iter().map(|p| p.x).sum::<f64>() / n,
            band.iter().map(|p| p.y).sum::<f64>() / n,
        ]
    };
    let mut centre = match cfg.centre {
        HeapCentre::Given(c) => c,
        HeapCentre::Centroid => {
            let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
            for &i in &kept {
                let w = radii[i].powi(3);
                sx += w * positions[i][0];
                sy += w * positions[i][1];
                sw += w;
            }
            [sx / sw, sy / sw]
        }
        HeapCentre::TopBand(f) => summit(&vec![true; points.len()], f),
    };

    // Sector assignment and median-profile outliers, for a given centre.
    let n_sec = cfg.sectors;
    let width = std::f64::consts::TAU / n_sec as f64;
    let profile_bin = cfg.surface.profile_bin_cells * cell;
    let floor = cfg.surface.outlier_floor * d;
    let sectorise = |centre: [f64; 2]| -> Sectored {
        let mut members: Vec<Vec<usize>> = vec![Vec::new(); n_sec];
        let mut polar = Vec::with_capacity(points.len());
        for (i, p) in points.iter().enumerate() {
            let (dx, dy) = (p.x - centre[0], p.y - centre[1]);
            let theta = dy.atan2(dx).rem_euclid(std::f64::consts::TAU);
            members[((theta / width) as usize).min(n_sec - 1)].push(i);
            polar.push((dx.hypot(dy), p.top));
        }
        let mut keep = vec![false; points.len()];
        let mut sectors = Vec::with_capacity(n_sec);
        let mut dropped = Vec::with_capacity(n_sec);
        for m in &members {
            let pts: Vec<(f64, f64)> = m.iter().map(|&i| polar[i]).collect();
            let mask = outlier_mask(&pts, profile_bin, cfg.surface.outlier_sigmas, floor);
            for (&i, &k) in m.iter().zip(&mask) {
                keep[i] = k;
            }
            dropped.push(mask.iter().filter(|k| !**k).count());
            sectors.push(
                pts.into_iter()
                    .zip(mask)
                    .filter(|(_, k)| *k)
                    .map(|(p, _)| p)
                    .collect(),
            );
        }
        Sectored {
            sectors,
            dropped,
            keep,
        }
    };
    let mut sec = sectorise(centre);
    if let HeapCentre::TopBand(f) = cfg.centre {
        // Second pass without the outliers: a column of spheres standing on
        // the flank (connected, so not a stray) must not pull the summit.
        centre = summit(&sec.keep, f);
        sec = sectorise(centre);
    }
    let Sectored {
        sectors: by_sector,
        dropped,
        keep,
    } = sec;
    let n_outliers = dropped.iter().sum();
    let top = points
        .iter()
        .zip(&keep)
        .filter(|(_, k)| **k)
        .map(|(p, _)| p.top)
        .fold(f64::NEG_INFINITY, f64::max);
    let height = top - base;

    let mut warnings = Vec::new();
    let mut sectors = Vec::with_capacity(n_sec);
    for (k, (pts, outl)) in by_sector.iter().zip(&dropped).enumerate() {
        let extent = pts.iter().map(|p| p.0).fold(0.0, f64::max);
        let mut s = SectorAngle {
            index: k,
            from_deg: k as f64 * 360.0 / n_sec as f64,
            to_deg: (k + 1) as f64 * 360.0 / n_sec as f64,
            angle_deg: None,
            fit: None,
            extent,
            n_outliers: *outl,
            failure: None,
        };
        match fit_flank(
            pts,
            base,
            height,
            cfg.lo_frac,
            cfg.hi_frac,
            cfg.surface.min_points,
        ) {
            Ok(f) => {
                s.angle_deg = Some(f.angle_deg());
                s.fit = Some(SectorFit {
                    angle_se_deg: f.angle_se_deg(),
                    slope: f.slope,
                    intercept: f.intercept,
                    r2: f.r2,
                    n_points: f.n_points,
                    radius_window: [f.u_from, f.u_to],
                    toe_radius: f.toe_u,
                });
            }
            Err(reason) => {
                warnings.push(Warning::FlankFailed {
                    flank: format!("sector {k} ({:.0}°–{:.0}°)", s.from_deg, s.to_deg),
                    reason: reason.clone(),
                });
                s.failure = Some(reason);
            }
        }
        sectors.push(s);
    }
    let angles: Vec<f64> = sectors.iter().filter_map(|s| s.angle_deg).collect();
    if angles.is_empty() {
        let detail = sectors
            .iter()
            .map(|s| {
                format!(
                    "sector {}: {}",
                    s.index,
                    s.failure.as_deref().unwrap_or("?")
                )
            })
            .collect::<Vec<_>>()
            .join("; ");
        return Err(MeasureError::NoFlank { what: WHAT, detail });
    }
    let (mean_deg, std_deg, min_deg, max_deg) = spread(&angles);
    let mut extents: Vec<f64> = sectors
        .iter()
        .filter(|s| s.extent > 0.0)
        .map(|s| s.extent)
        .collect();
    extents.sort_unstable_by(f64::total_cmp);
    let base_radius = if extents.is_empty() {
        0.0
    } else {
        extents[extents.len() / 2]
    };

    if height < cfg.min_height_particles * particle_size {
        warnings.push(Warning::HeapTooLow {
            height,
            particle_size,
            min_particles: cfg.min_height_particles,
        });
    }
    if let Some(p) = cfg.pedestal {
        let n = kept
            .iter()
            .filter(|&&i| {
                let r = (positions[i][0] - p.centre[0]).hypot(positions[i][1] - p.centre[1]);
                r + radii[i] >= p.radius - 0.5 * d
            })
            .count();
        if n > 0 {
            warnings.push(Warning::ReachesPedestalEdge {
                n_spheres: n,
                pedestal_radius: p.radius,
            });
        }
    }
    if std_deg > cfg.max_sector_std_deg {
        warnings.push(Warning::LargeSectorSpread {
            std_deg,
            min_deg,
            max_deg,
            limit_deg: cfg.max_sector_std_deg,
        });
    }
    let n_rejected = positions.len() - kept.len();
    // More than 5 % rejected means the "heap" is not one body: worth a look.
    if n_rejected * 20 > positions.len() {
        warnings.push(Warning::ManyStrays {
            n_rejected,
            n_total: positions.len(),
        });
    }
    Ok(HeapAngle {
        mean_deg,
        std_deg,
        min_deg,
        max_deg,
        n_valid_sectors: angles.len(),
        sectors,
        centre,
        base_z: base,
        heap_height: height,
        base_radius,
        particle_size,
        cell_size: cell,
        height_in_particles: height / particle_size,
        n_spheres: positions.len(),
        n_heap_spheres: kept.len(),
        n_rejected_spheres: n_rejected,
        n_components,
        n_surface_points: points.len(),
        n_isolated_cells: n_isolated,
        n_outliers,
        warnings,
    })
}
