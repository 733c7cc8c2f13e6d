//! The report's input: everything the renderer draws, as plain numbers.
//!
//! This is the contract between the CLI (which collects results from the
//! cache) and the renderer. It holds no behaviour of the pipeline: every
//! value here was computed elsewhere and is only drawn. Every part is an
//! `Option` or a `Vec`, and every struct field has a serde default, so a
//! campaign that has only partly run still deserializes and renders; absent
//! parts are shown as "not computed yet", never invented.
//!
//! Units: every quantity carries its unit in a field name (`_mm`, `_pa`,
//! `_s`, `_kg`) or in an explicit `unit` string that is printed verbatim on
//! the axis. Parameters use the canonical SI units of `demflow-engine-api`.

use serde::{Deserialize, Serialize};

/// Everything one report shows. Build it, then call [`crate::render_html`].
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ReportData {
    /// Campaign name, shown as the page title.
    pub campaign: String,
    /// The engine the results came from (the `--engine` of `demflow report`).
    pub engine: Option<EngineInfo>,
    /// When the report was generated, as the caller wants it printed. Passed
    /// in (not read from the clock) so that the same cache renders the same
    /// bytes.
    pub generated_at: Option<String>,
    /// The command that computes what is missing, e.g.
    /// `demflow run campaigns/iron-ore.yaml --cache .demflow`. Printed in
    /// every "not computed yet" note; when absent the notes say
    /// `demflow run <campaign>`.
    pub run_command: Option<String>,
    /// The calibrated parameter set, one row per DEM parameter.
    pub parameters: Vec<ParameterRow>,
    /// The framework (boxes 1–5 and the stage order).
    pub framework: Option<FrameworkGraph>,
    /// Every one-variable calibration stage (stages 1, 3, 4, 5 of the
    /// dissertation), in stage order.
    pub one_d: Vec<OneDStage>,
    /// The two-variable stage (the particle–particle friction pair).
    pub pair: Option<PairStage>,
    /// The Jenike wall-shear detail behind stage 1.
    pub wall_shear: Option<WallShear>,
    /// Verification: every rerun at calibrated values against the lab.
    pub verification: Vec<VerificationRow>,
    /// One-at-a-time sensitivity, one set per response.
    pub sensitivity: Vec<SensitivitySet>,
    /// Validation in the silo and the chute.
    pub validation: Option<Validation>,
    /// Side views of final particle states (repose rigs, silo, chute).
    pub side_views: Vec<SideView>,
    /// Provenance of every node the report draws on.
    pub provenance: Vec<ProvenanceRow>,
    /// Stages (or whole sections) that have not run yet.
    pub missing: Vec<MissingStage>,
    /// Campaign-wide warnings not tied to one stage.
    pub warnings: Vec<String>,
    /// Plain tables drawn after the sensitivity section (the fixed-point
    /// rounds and the stage-coupling sensitivities), see [`TableSection`].
    pub tables: Vec<TableSection>,
}

/// A section that is one table of text cells, drawn as given (escaped).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TableSection {
    /// HTML id of the section.
    pub id: String,
    /// Section title.
    pub title: String,
    /// One paragraph above the table (the outcome in words).
    pub summary: String,
    /// Column headers.
    pub headers: Vec<String>,
    /// Rows of cells (one per header).
    pub rows: Vec<Vec<String>>,
}

/// The engine that produced the results.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EngineInfo {
    /// Engine name, e.g. `embedded`, `liggghts`, `import`.
    pub name: String,
    /// Engine version string, e.g. `3.8.0`.
    pub version: Option<String>,
}

/// Where a parameter's value comes from (the framework's parameter kinds).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ParameterSource {
    /// Taken from the literature (box 2).
    Literature,
    /// Measured directly in a lab test (box 1).
    LabTest,
    /// Calibrated in a stage of box 5.
    Stage,
    /// A provisional value used until its stage runs.
    Provisional,
    /// Not known (e.g. its stage has not run).
    #[default]
    Unknown,
}

/// One row of the calibrated parameter table.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ParameterRow {
    /// Canonical parameter name, e.g. `mu_pw_s`.
    pub name: String,
    /// Symbol as printed, e.g. `μ_pw,s`. Falls back to `name` when empty.
    pub symbol: String,
    /// The value; `None` when not computed yet.
    pub value: Option<f64>,
    /// Unit, e.g. `kg/m³`, `-`.
    pub unit: String,
    /// Kind of source.
    pub source: ParameterSource,
    /// Which lab test, reference or stage, e.g. `drop test`, `stage 1`.
    pub source_detail: Option<String>,
    /// R² of the fit that produced the value (calibrated parameters).
    pub r2: Option<f64>,
    /// 95 % interval of the value `[lo, hi]` (calibrated parameters).
    pub ci95: Option<[f64; 2]>,
    /// The design range the value was solved inside `[lo, hi]`.
    pub design_range: Option<[f64; 2]>,
    /// Key of the node that produced the value, to look up in provenance.
    pub node: Option<String>,
}

/// Computed, missing or failed: the state of a cache node or a stage.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NodeStatus {
    /// In the cache.
    Computed,
    /// Not in the cache yet.
    #[default]
    Missing,
    /// Ran and failed (the error is in the row's message).
    Failed,
}

/// The calibration framework as a diagram: input boxes 1–4 feed the
/// sequential stages of box 5.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FrameworkGraph {
    /// Boxes 1–4 (direct measurement, literature, bulk lab tests, particle
    /// model). Box 5 is drawn from `stages`.
    pub boxes: Vec<FrameworkBox>,
    /// The stages of box 5, in calibration order.
    pub stages: Vec<FrameworkStage>,
}

/// One input box of the framework.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FrameworkBox {
    /// Box number, 1–4.
    pub number: u32,
    /// Title, e.g. `Direct measurement`.
    pub title: String,
    /// What the box provides, e.g. `e_pp = 0.42 (drop test)`.
    pub items: Vec<String>,
}

/// One stage of box 5.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FrameworkStage {
    /// Stage number in calibration order.
    pub number: u32,
    /// Stage name, e.g. `wall friction`.
    pub name: String,
    /// Parameters it calibrates, as printed.
    pub calibrates: Vec<String>,
    /// Rig(s) it runs, e.g. `wall_shear`.
    pub rig: String,
    /// Whether its result is in the cache.
    pub status: NodeStatus,
}

impl FrameworkGraph {
    /// The four input boxes with the dissertation's titles and no items,
    /// plus the given stages; callers fill in `items` from the campaign.
    pub fn with_standard_boxes(stages: Vec<FrameworkStage>) -> Self {
        let titles = [
            "Direct measurement (lab)",
            "Literature values",
            "Bulk-response lab tests",
            "DEM particle model",
        ];
        let boxes = titles
            .iter()
            .enumerate()
            .map(|(i, t)| FrameworkBox {
                number: i as u32 + 1,
                title: (*t).to_string(),
                items: Vec::new(),
            })
            .collect();
        FrameworkGraph { boxes, stages }
    }
}

/// An axis quantity: a name and its unit.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Quantity {
    /// Name or symbol as printed, e.g. `μ_pw,s`, `wall friction angle`.
    pub name: String,
    /// Unit as printed, e.g. `deg`, `kg/m³`, `-`.
    pub unit: String,
}

/// A closed interval `[lo, hi]`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Range {
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
}

/// A lab target with its uncertainty.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Target {
    /// The lab value the stage solves for.
    pub value: f64,
    /// Half-width of the band drawn around `value` (the campaign decides
    /// which: a 95 % half-width, a standard deviation, a reading error);
    /// `None` draws no band.
    pub uncertainty: Option<f64>,
    /// What `uncertainty` is, for the legend, e.g. `±1° reading error`.
    pub uncertainty_label: Option<String>,
}

/// One simulated design point of a 1-D stage.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DesignPoint {
    /// The parameter value simulated.
    pub x: f64,
    /// The measured response; `None` when the simulation has not run (drawn
    /// as a hollow marker on the axis, not as a value).
    pub y: Option<f64>,
    /// Key of the simulation node.
    pub node: Option<String>,
    /// The sequential-design round that added it (0: the initial design).
    pub round: usize,
}

/// The standard uncertainty of a stage's calibrated value before a round
/// of a sequential design, or after the last one.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RoundStep {
    /// 1-based round; the entry after the last round has `round` = rounds + 1.
    pub round: usize,
    /// Simulations so far (initial design and earlier rounds).
    pub simulations: usize,
    /// Standard uncertainty of the calibrated value at that point.
    pub sigma: Option<f64>,
    /// Points this round added (0 for the final entry).
    pub added: usize,
    /// Why the rounds stopped here, if they did.
    pub stop_reason: Option<String>,
}

/// A polynomial fit `y = Σ coeffs[k] x^k`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PolyFit {
    /// Order (1 = line, 2 = quadratic).
    pub order: usize,
    /// Coefficients, constant first.
    pub coeffs: Vec<f64>,
    /// Coefficient of determination.
    pub r2: Option<f64>,
}

impl PolyFit {
    /// The fitted value at `x` (Horner).
    pub fn eval(&self, x: f64) -> f64 {
        self.coeffs.iter().rev().fold(0.0, |acc, c| acc * x + c)
    }
}

/// The solution of a 1-D stage.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Solution1D {
    /// The calibrated parameter value.
    pub x: f64,
    /// Lower end of its 95 % interval.
    pub lo95: Option<f64>,
    /// Upper end of its 95 % interval.
    pub hi95: Option<f64>,
}

/// A one-variable calibration stage: response versus one parameter.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct OneDStage {
    /// Short identifier used in HTML ids, e.g. `stage1`. Only ASCII
    /// letters, digits, `-` and `_` are kept.
    pub id: String,
    /// Title, e.g. `Stage 1: particle–wall sliding friction`.
    pub name: String,
    /// The parameter on the x axis.
    pub parameter: Quantity,
    /// The response on the y axis.
    pub response: Quantity,
    /// The design points.
    pub points: Vec<DesignPoint>,
    /// Fits, typically 1st and 2nd order.
    pub fits: Vec<PolyFit>,
    /// Which fit order the solution uses.
    pub chosen_order: Option<usize>,
    /// The lab target.
    pub target: Option<Target>,
    /// The calibrated value and its 95 % interval.
    pub solution: Option<Solution1D>,
    /// The design range (the fit is valid only inside it).
    pub design_range: Option<Range>,
    /// Warnings of the stage (target outside the response range, no root…).
    pub warnings: Vec<String>,
    /// Whether the stage's fit is in the cache.
    pub status: NodeStatus,
    /// Uncertainty before each round of a sequential design and after the
    /// last (empty without precision targets).
    pub rounds: Vec<RoundStep>,
    /// Precision target (standard uncertainty), when the stage has one.
    pub precision_target: Option<f64>,
}

/// One simulated design point of the pair stage.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PairPoint {
    /// First parameter.
    pub x1: f64,
    /// Second parameter.
    pub x2: f64,
    /// Response; `None` when not simulated yet.
    pub y: Option<f64>,
    /// Key of the simulation node.
    pub node: Option<String>,
    /// The sequential-design round that added it (0: the initial design).
    pub round: usize,
}

/// A fitted 2nd-order response surface
/// `y = b0 + b1 x1 + b2 x2 + b11 x1² + b22 x2² + b12 x1 x2`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Surface {
    /// The response, e.g. `full-pipe angle of repose`, unit `deg`.
    pub response: Quantity,
    /// `[b0, b1, b2, b11, b22, b12]`; `None` when not fitted yet.
    pub coeffs: Option<[f64; 6]>,
    /// R² of the 2nd-order surface.
    pub r2: Option<f64>,
    /// R² of the 1st-order surface, for comparison.
    pub r2_first_order: Option<f64>,
    /// The lab target.
    pub target: Option<Target>,
    /// The CCD points of this response.
    pub points: Vec<PairPoint>,
}

impl Surface {
    /// The surface value at `(x1, x2)`, `None` when not fitted.
    pub fn eval(&self, x1: f64, x2: f64) -> Option<f64> {
        self.coeffs.map(|b| {
            b[0] + b[1] * x1 + b[2] * x2 + b[3] * x1 * x1 + b[4] * x2 * x2 + b[5] * x1 * x2
        })
    }
}

/// A two-dimensional point `(x1, x2)`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Point2 {
    /// First coordinate.
    pub x1: f64,
    /// Second coordinate.
    pub x2: f64,
}

/// The 95 % confidence region of the pair's solution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Region95 {
    /// An ellipse in parameter coordinates.
    Ellipse {
        /// Centre.
        centre: Point2,
        /// Semi-axis lengths `[a, b]` in parameter units.
        semi_axes: [f64; 2],
        /// Angle of the first semi-axis from the x1 axis, degrees,
        /// counter-clockwise, measured in parameter coordinates.
        angle_deg: f64,
    },
    /// A closed polygon (e.g. from a grid or bootstrap).
    Polygon {
        /// Vertices in order; the last joins the first.
        points: Vec<Point2>,
    },
}

/// The two-variable stage: two response surfaces solved simultaneously.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PairStage {
    /// Short identifier used in HTML ids, e.g. `stage2`.
    pub id: String,
    /// Title, e.g. `Stage 2: particle–particle friction pair`.
    pub name: String,
    /// The first parameter (x axis).
    pub x1: Quantity,
    /// The second parameter (y axis).
    pub x2: Quantity,
    /// The design box `[x1 range, x2 range]` the surfaces are drawn over;
    /// when absent, the extent of the CCD points.
    pub design_box: Option<[Range; 2]>,
    /// The response surfaces (two for the friction pair).
    pub surfaces: Vec<Surface>,
    /// The calibrated point (where the two target contours cross).
    pub solution: Option<Point2>,
    /// The 95 % region of the solution.
    pub region95: Option<Region95>,
    /// Angle at which the two target contours cross, degrees (90° pins the
    /// pair down best, near 0° hardly at all).
    pub crossing_angle_deg: Option<f64>,
    /// Per parameter (x1, x2): its standard uncertainty before each round
    /// that added points and after the last (empty without precision
    /// targets).
    pub rounds: [Vec<RoundStep>; 2],
    /// Per parameter: the precision target (standard uncertainty), if any.
    pub precision_targets: [Option<f64>; 2],
    /// Warnings (identifiability, no intersection in the box…).
    pub warnings: Vec<String>,
    /// Whether the stage's solution is in the cache.
    pub status: NodeStatus,
}

/// Shear stress versus liner displacement for one normal load.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ShearSeries {
    /// Legend label, e.g. `7.5 kg`.
    pub label: String,
    /// Mean normal stress over the window, Pa.
    pub normal_stress_pa: Option<f64>,
    /// Liner displacement, mm.
    pub displacement_mm: Vec<f64>,
    /// Shear stress, Pa; same length as `displacement_mm`.
    pub shear_stress_pa: Vec<f64>,
    /// Mean shear stress over the averaging window, Pa.
    pub mean_shear_pa: Option<f64>,
}

/// One (σ, τ) point of the wall yield locus.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TauSigmaPoint {
    /// Normal stress, Pa.
    pub sigma_pa: f64,
    /// Shear stress, Pa.
    pub tau_pa: f64,
    /// Legend group, e.g. `simulated` or `lab experiment 1`.
    pub group: String,
}

/// A straight line `τ = intercept + slope · σ`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LineFit {
    /// Intercept, Pa.
    pub intercept: f64,
    /// Slope (dimensionless).
    pub slope: f64,
    /// Coefficient of determination.
    pub r2: Option<f64>,
    /// Legend label, e.g. `simulated, μ_pw,s = 0.47`.
    pub label: String,
}

/// The Jenike wall-shear detail.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct WallShear {
    /// Title of the run shown, e.g. `μ_pw,s = 0.47 (verification)`.
    pub title: String,
    /// One series per normal load.
    pub series: Vec<ShearSeries>,
    /// Averaging window on the displacement axis, mm.
    pub window_mm: Option<Range>,
    /// Points of the τ–σ plot (simulated and lab).
    pub tau_sigma: Vec<TauSigmaPoint>,
    /// Fitted lines of the τ–σ plot.
    pub fits: Vec<LineFit>,
}

/// One verified response.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct VerificationRow {
    /// Response as printed, e.g. `bulk density, large container`.
    pub response: String,
    /// Unit.
    pub unit: String,
    /// Simulated value at the calibrated parameters; `None` when not run.
    pub simulated: Option<f64>,
    /// Lab value.
    pub lab: Option<f64>,
    /// Lab uncertainty (same meaning as [`Target::uncertainty`]).
    pub lab_uncertainty: Option<f64>,
    /// Key of the simulation node.
    pub node: Option<String>,
}

impl VerificationRow {
    /// `100 (simulated − lab) / lab`, `None` when either is missing or the
    /// lab value is zero.
    pub fn percent_difference(&self) -> Option<f64> {
        match (self.simulated, self.lab) {
            (Some(s), Some(l)) if l != 0.0 => Some(100.0 * (s - l) / l),
            _ => None,
        }
    }
}

/// One one-at-a-time change of the sensitivity study.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SensitivityEntry {
    /// What was changed, e.g. `μ_pp,s = 0.1`.
    pub label: String,
    /// Deviation of the response from the calibrated run, %; `None` when
    /// not computed.
    pub deviation_pct: Option<f64>,
    /// Key of the simulation node.
    pub node: Option<String>,
}

/// The sensitivity of one response.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SensitivitySet {
    /// Short identifier used in HTML ids, e.g. `bulk_density`.
    pub id: String,
    /// Response, e.g. `bulk density`, unit `kg/m³`.
    pub response: Quantity,
    /// The response at the calibrated values.
    pub baseline: Option<f64>,
    /// The changes.
    pub entries: Vec<SensitivityEntry>,
}

/// A time series of mass.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MassSeries {
    /// Legend label.
    pub label: String,
    /// Time, s.
    pub time_s: Vec<f64>,
    /// Mass, kg; same length as `time_s`.
    pub mass_kg: Vec<f64>,
}

/// Silo discharge: mass remaining versus time against the lab flow rate.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SiloValidation {
    /// Short identifier used in HTML ids, e.g. `dry`.
    pub id: String,
    /// Title, e.g. `Silo discharge, dry`.
    pub title: String,
    /// Simulated mass remaining in the silo.
    pub simulated: Option<MassSeries>,
    /// Lab load-cell trace of mass remaining, if available.
    pub lab: Option<MassSeries>,
    /// Simulated flow rate (|slope| of the fitted middle), kg/s.
    pub simulated_rate_kg_s: Option<f64>,
    /// Time window of that fit, s.
    pub rate_window_s: Option<Range>,
    /// Lab mean flow rate, kg/s; drawn as a line of that slope through the
    /// simulated curve at the start of the window.
    pub lab_rate_kg_s: Option<f64>,
}

/// Mass remaining on the chute, simulated against lab.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ChuteRow {
    /// Case, e.g. `dry`, `moist`, `dry, μ_pp,s +10 %`.
    pub label: String,
    /// Simulated remaining mass, kg.
    pub simulated_kg: Option<f64>,
    /// Lab remaining mass, kg.
    pub lab_kg: Option<f64>,
    /// Lab uncertainty, kg.
    pub lab_uncertainty_kg: Option<f64>,
    /// Key of the simulation node.
    pub node: Option<String>,
}

/// Validation in geometries not used for calibration.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Validation {
    /// Silo discharges (dry, moist…).
    pub silo: Vec<SiloValidation>,
    /// Chute remaining mass per case.
    pub chute: Vec<ChuteRow>,
    /// Mass on the chute versus time, if recorded.
    pub chute_series: Vec<MassSeries>,
}

/// One particle (sphere) of a side view, projected on the x–z plane.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Circle {
    /// Horizontal position, in the view's length unit.
    pub x: f64,
    /// Height, in the view's length unit.
    pub z: f64,
    /// Radius, in the view's length unit.
    pub r: f64,
    /// Colour value (height, speed…), in `colour_by`'s unit.
    pub value: f64,
}

/// A fitted straight line drawn on a side view (e.g. a repose flank).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ViewLine {
    /// Legend label, e.g. `left flank 35.2°`.
    pub label: String,
    /// Start `[x, z]`.
    pub from: [f64; 2],
    /// End `[x, z]`.
    pub to: [f64; 2],
}

/// A side view of a final particle state.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SideView {
    /// Short identifier used in HTML ids, e.g. `full_pipe`.
    pub id: String,
    /// Title, e.g. `Full pipe, calibrated frictions`.
    pub title: String,
    /// Length unit of x, z and r, e.g. `mm`.
    pub length_unit: String,
    /// What the colour shows, e.g. `height` with unit `mm`.
    pub colour_by: Quantity,
    /// The particles. Drawn in the given order, so later circles cover
    /// earlier ones (sort by depth, far first, for a true side view).
    pub circles: Vec<Circle>,
    /// Fitted lines, e.g. repose flanks (drawn red, with a legend entry).
    pub lines: Vec<ViewLine>,
    /// Rig outline as polylines of `[x, z]` points (pipe, pedestal, silo
    /// walls, chute), drawn thin and dark, without a legend entry.
    pub walls: Vec<Vec<[f64; 2]>>,
    /// Key of the simulation node.
    pub node: Option<String>,
}

/// A lab file used by a node, with its content hash.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LabFile {
    /// Path as given in the campaign.
    pub path: String,
    /// Content hash, e.g. BLAKE3 hex.
    pub hash: String,
}

/// Provenance of one node.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ProvenanceRow {
    /// Human-readable node id, e.g. `stage1/sim/mu_pw_s=0.4`.
    pub node_id: String,
    /// Content-hash key in the cache.
    pub key: String,
    /// Engine name (simulation nodes).
    pub engine: Option<String>,
    /// Engine version.
    pub engine_version: Option<String>,
    /// Rig settings summary, e.g. `preset quick (geometry ×0.5, particles ×2)`.
    pub settings: Option<String>,
    /// Lab files the node read.
    pub lab_files: Vec<LabFile>,
    /// Wall time of the computation, s.
    pub wall_seconds: Option<f64>,
    /// Computed, missing or failed.
    pub status: NodeStatus,
    /// Error or note.
    pub message: Option<String>,
}

/// A stage or section that has not run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MissingStage {
    /// Stage or section, e.g. `stage 3 (bulk density)`.
    pub stage: String,
    /// Why, e.g. `4 of 4 simulations not in the cache`.
    pub reason: String,
}
