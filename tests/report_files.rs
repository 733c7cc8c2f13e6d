//! The report's file-based parts (wall-shear series, silo and chute mass
//! series, side views with repose lines), end to end through the library:
//! a SYNTHETIC engine writes files in the formats the rigs crate writes
//! (`shear.csv`, `discharge.csv`, `particles_final.vtk`, the measurement
//! details), the iron-ore campaign runs on it into a cache, and
//! [`demflow::report_data::collect`] maps the cache into the report.
//! Every number is a known function of the inputs, so the test checks the
//! mapping (units, columns, per-load grouping), not the physics.

mod common;
mod report_browser;

use std::fmt::Write as _;
use std::path::Path;

use demflow::campaign;
use demflow::eval::DemflowEvaluator;
use demflow::expand::{expand, select_targets};
use demflow::report_data::{ReportInputs, collect};
use demflow_core::{Cache, Graph, RunOptions};
use demflow_engine_api::{Engine, EngineError, ProgressSink, SimOutput, SimRequest};
use serde_json::json;

/// Ring area of the synthetic wall-shear rig, m².
const AREA: f64 = 7.0e-3;
/// Normal loads of the synthetic wall-shear rig, N.
const LOADS: [f64; 4] = [20.0, 40.0, 60.0, 80.0];
/// Spheres in every synthetic snapshot.
const SPHERES: usize = 120;

/// Writes files like the embedded rigs; responses from tests/common's
/// known functions.
struct FileEngine;

fn p(r: &SimRequest, name: &str) -> f64 {
    r.params.get(name).copied().unwrap_or(0.0)
}

fn io(rig: &str) -> impl Fn(std::io::Error) -> EngineError + '_ {
    move |e| EngineError::Failed {
        rig: rig.into(),
        message: e.to_string(),
    }
}

/// A cone of spheres of the given flank angle on z = 0, centred at x = 0.
fn write_heap(dir: &Path, angle_deg: f64) -> std::io::Result<()> {
    let mut pts = String::new();
    let mut rad = String::new();
    let slope = angle_deg.to_radians().tan();
    for i in 0..SPHERES {
        let r = 0.05 * (i as f64 / SPHERES as f64);
        let a = i as f64 * 2.4;
        let z = (0.05 - r) * slope;
        writeln!(pts, "{:e} {:e} {:e}", r * a.cos(), r * a.sin(), z).unwrap();
        writeln!(rad, "{:e}", if i % 2 == 0 { 1.5e-3 } else { 5e-4 }).unwrap();
    }
    std::fs::write(
        dir.join("particles_final.vtk"),
        format!(
            "# vtk DataFile Version 3.0\ndemflow-dem particles t=1e0\nASCII\nDATASET POLYDATA\n\
             POINTS {SPHERES} double\n{pts}VERTICES {SPHERES} {}\nPOINT_DATA {SPHERES}\n\
             SCALARS radius double 1\nLOOKUP_TABLE default\n{rad}",
            2 * SPHERES
        ),
    )
}

/// Heap details as demflow-measure's `HeapAngle` serialises them: eight
/// sectors, each flank z = h − tan(θ)·r on r ∈ [10, 40] mm.
fn heap_details(angle_deg: f64) -> serde_json::Value {
    let slope = -angle_deg.to_radians().tan();
    let sectors: Vec<_> = (0..8)
        .map(|k| {
            json!({"index": k, "from_deg": 45.0 * k as f64, "to_deg": 45.0 * (k + 1) as f64,
                   "angle_deg": angle_deg,
                   "fit": {"slope": slope, "intercept": -slope * 0.05, "radius_window": [0.01, 0.04], "r2": 0.99}})
        })
        .collect();
    json!({"heap": {"mean_deg": angle_deg, "centre": [0.0, 0.0], "sectors": sectors}})
}

/// The silo's mass: 10 kg draining at `rate` kg/s; the chute holds what has
/// left the silo up to `remaining` kg.
fn write_discharge(dir: &Path, rate: f64, remaining: f64) -> std::io::Result<()> {
    let mut s = String::from("time_s,silo_mass_kg,chute_mass_kg\n");
    for i in 0..=40 {
        let t = 0.5 * i as f64;
        let m = (10.0 - rate * t).max(0.0);
        writeln!(s, "{t:e},{m:e},{:e}", (10.0 - m).min(remaining)).unwrap();
    }
    std::fs::write(dir.join("discharge.csv"), s)
}

impl Engine for FileEngine {
    fn name(&self) -> &str {
        "synthetic-files"
    }
    fn version(&self) -> String {
        "1".into()
    }
    fn validate_settings(&self, _: &str, _: &serde_json::Value) -> Result<(), EngineError> {
        Ok(())
    }
    fn rig_schema(&self, rig: &str) -> Result<demflow_engine_api::RigSchema, EngineError> {
        demflow_rigs::EmbeddedEngine::new().rig_schema(rig)
    }
    fn run(
        &self,
        r: &SimRequest,
        _: Option<&Path>,
        out: &Path,
        _: &dyn ProgressSink,
    ) -> Result<SimOutput, EngineError> {
        let rig = r.rig.as_str();
        let e = io(rig);
        let mut o = SimOutput::default();
        match rig {
            "wall_shear" => {
                let phi = common::wall_friction_angle(p(r, "mu_pw_s"));
                let tan = phi.to_radians().tan();
                let mut csv = String::from(
                    "load_index,load_N,time_s,displacement_m,normal_force_N,shear_force_N,lid_force_N\n",
                );
                let mut loads = Vec::new();
                for (k, load) in LOADS.iter().enumerate() {
                    for i in 0..=50 {
                        let d = 1e-4 * i as f64;
                        let f = tan * load * (1.0 - (-d / 5e-4).exp());
                        writeln!(
                            csv,
                            "{},{load:e},{:e},{d:e},{load:e},{f:e},{load:e}",
                            k + 1,
                            d
                        )
                        .unwrap();
                    }
                    loads.push(
                        json!({"normal_stress": load / AREA, "shear_stress": tan * load / AREA,
                                      "window": {"from": 0.002, "to": 0.005}}),
                    );
                }
                std::fs::write(out.join("shear.csv"), csv).map_err(&e)?;
                o.responses.insert("wall_friction_angle".into(), phi);
                o.series.insert("shear".into(), "shear.csv".into());
                o.details = json!({"ring_area": AREA, "wall_friction": {"angle_deg": phi, "slope": tan, "intercept": 0.0, "loads": loads}});
            }
            "full_pipe" | "split_pipe" => {
                let (s, rr) = (p(r, "mu_pp_s"), p(r, "mu_pp_r"));
                let a = if rig == "full_pipe" {
                    common::full_pipe_angle(s, rr)
                } else {
                    common::split_pipe_angle(s, rr) + 5e-5 * p(r, "ed_c")
                };
                write_heap(out, a).map_err(&e)?;
                o.responses.insert("repose_angle".into(), a);
                o.files.push("particles_final.vtk".into());
                o.details = heap_details(a);
            }
            "double_cell" => {
                write_heap(out, 30.0).map_err(&e)?;
                o.responses.insert("drained_angle".into(), 40.0);
                o.responses.insert("poured_angle".into(), 30.0);
                o.files.push("particles_final.vtk".into());
                o.details = json!({"angles": {"poured_right": {"slope": -0.577, "toe_x": 0.05, "base_z": 0.0,
                    "x_window": [0.01, 0.04], "angle_deg": 30.0}}});
            }
            "bulk_density" => {
                o.responses
                    .insert("bulk_density".into(), common::bulk_density(p(r, "rho_p")));
            }
            "inclined_plane" => {
                o.responses
                    .insert("sliding_angle".into(), common::sliding_angle(p(r, "ed_a")));
            }
            "silo" | "chute" => {
                let rate = 0.8 + 0.2 * p(r, "mu_pp_s");
                let remaining = 0.5 + p(r, "mu_pw_s");
                write_discharge(out, rate, remaining).map_err(&e)?;
                write_heap(out, 20.0).map_err(&e)?;
                o.series.insert("discharge".into(), "discharge.csv".into());
                o.files.push("particles_final.vtk".into());
                o.responses.insert("mass_flow_rate".into(), rate);
                o.responses.insert("remaining_mass".into(), remaining);
                o.details = json!({"discharge": {"mass_flow_rate": {"rate": rate, "t_from": 2.0, "t_to": 8.0}}});
            }
            other => {
                return Err(EngineError::Failed {
                    rig: other.into(),
                    message: "unknown rig".into(),
                });
            }
        }
        Ok(o)
    }
}

#[test]
fn file_based_parts_are_read_from_the_cache_entries() {
    let ws = common::Workspace::new();
    let c = campaign::load(&ws.campaign()).unwrap();
    let engine = FileEngine;
    let x = expand(&c, &engine).unwrap();
    let graph = Graph::new(x.nodes.clone()).unwrap();
    let cache = Cache::open(ws.cache()).unwrap();
    let ev = DemflowEvaluator::new(&c, &engine, &x);
    let all = select_targets(&c, &x.nodes, &[]).unwrap();
    let opts = RunOptions {
        estimates: Default::default(),
        jobs: 2,
        keep_going: false,
        namespace: c.name.clone(),
        wait_for_lock: true,
    };
    let report = demflow_core::run(
        &graph,
        &ev,
        &cache,
        &all,
        &opts,
        &demflow_core::NoopObserver,
    )
    .unwrap();
    assert!(report.success(), "{:?}", report.failed);

    let plan = demflow_core::plan(&graph, &ev, &cache, &all, &c.name).unwrap();
    assert!(plan.is_up_to_date());
    let data = collect(&ReportInputs {
        campaign: &c,
        engine: &engine,
        expanded: &x,
        plan: &plan,
        run_command: None,
        generated_at: None,
        failed: &[],
    });
    assert!(data.missing.is_empty(), "{:?}", data.missing);
    assert!(
        data.warnings
            .iter()
            .all(|w| !w.contains(".csv") && !w.contains(".vtk")),
        "{:?}",
        data.warnings
    );

    // Wall shear: the verification run at the calibrated μ_pw,s, one series
    // per load, displacement in mm and stress = force / ring area in Pa.
    let ws_ = data.wall_shear.as_ref().expect("wall shear drawn");
    assert!(ws_.title.contains("verify/wall_friction"), "{}", ws_.title);
    assert_eq!(ws_.series.len(), LOADS.len());
    let mu = data
        .parameters
        .iter()
        .find(|p| p.name == "mu_pw_s")
        .unwrap()
        .value
        .unwrap();
    let tan = common::wall_friction_angle(mu).to_radians().tan();
    for (s, load) in ws_.series.iter().zip(LOADS) {
        assert_eq!(s.displacement_mm.len(), 51);
        assert!((s.displacement_mm[50] - 5.0).abs() < 1e-9);
        let tau = tan * load * (1.0 - (-5e-3_f64 / 5e-4).exp()) / AREA;
        assert!(
            (s.shear_stress_pa[50] - tau).abs() < 1e-6 * tau,
            "{} vs {tau}",
            s.shear_stress_pa[50]
        );
        assert_eq!(s.normal_stress_pa, Some(load / AREA));
    }
    let w = ws_.window_mm.unwrap();
    assert!((w.lo - 2.0).abs() < 1e-9 && (w.hi - 5.0).abs() < 1e-9);
    // Simulated locus points plus the lab's (two experiments × four steps).
    assert_eq!(
        ws_.tau_sigma
            .iter()
            .filter(|p| p.group == "simulated")
            .count(),
        4
    );
    assert_eq!(
        ws_.tau_sigma
            .iter()
            .filter(|p| p.group.starts_with("lab"))
            .count(),
        8
    );
    assert!(ws_.fits.iter().any(|f| (f.slope - tan).abs() < 1e-12));

    // Validation: silo series from discharge.csv, chute remaining mass.
    let v = data.validation.as_ref().unwrap();
    let silo = &v.silo[0];
    let s = silo.simulated.as_ref().expect("silo series");
    assert_eq!(s.time_s.len(), 41);
    assert!((s.mass_kg[0] - 10.0).abs() < 1e-12);
    assert_eq!(silo.rate_window_s.map(|r| (r.lo, r.hi)), Some((2.0, 8.0)));
    assert!(silo.lab_rate_kg_s.is_some());
    assert_eq!(v.chute.len(), 2);
    assert_eq!(v.chute_series.len(), 2);

    // Side views: one per rig with a snapshot, lengths in mm, with lines.
    let ids: Vec<&str> = data.side_views.iter().map(|s| s.id.as_str()).collect();
    assert_eq!(
        ids,
        [
            "verify-full_pipe",
            "verify-split_pipe",
            "verify-double_cell_drained",
            "valid-silo_dry",
            "valid-chute_dry"
        ]
    );
    for sv in &data.side_views {
        assert_eq!(sv.circles.len(), SPHERES, "{}", sv.id);
        let top = sv.circles.iter().map(|c| c.z).fold(f64::MIN, f64::max);
        let r = sv.circles.iter().map(|c| c.r).fold(f64::MIN, f64::max);
        assert!((r - 1.5).abs() < 1e-9, "radii in mm");
        assert!(top > 1.0 && top < 100.0, "heights in mm: {top}");
    }
    let pipe = &data.side_views[0];
    assert_eq!(pipe.lines.len(), 2, "{:?}", pipe.lines);
    // The right flank ends at r = 40 mm at height (50 − 40)·tanθ mm.
    let a = common::full_pipe_angle(
        data.parameters
            .iter()
            .find(|p| p.name == "mu_pp_s")
            .unwrap()
            .value
            .unwrap(),
        data.parameters
            .iter()
            .find(|p| p.name == "mu_pp_r")
            .unwrap()
            .value
            .unwrap(),
    );
    let right = pipe
        .lines
        .iter()
        .find(|l| l.label.starts_with("right"))
        .unwrap();
    assert!((right.to[0] - 40.0).abs() < 1e-9);
    assert!(
        (right.to[1] - 10.0 * a.to_radians().tan()).abs() < 1e-6,
        "{right:?} at {a}°"
    );
    assert_eq!(data.side_views[2].lines.len(), 1);

    // Every plot is in the page and renders in the browser.
    let dir = ws.path("report");
    let file = demflow_report::write_html(&dir, &data).unwrap();
    // To look at it: DEMFLOW_TEST_REPORT_OUT=/some/dir.html keeps a copy.
    if let Some(keep) = std::env::var_os("DEMFLOW_TEST_REPORT_OUT") {
        std::fs::copy(&file, keep).unwrap();
    }
    let figures = demflow_report::figure_ids(&data).all();
    for f in [
        "fig-wall-shear-series",
        "fig-wall-shear-locus",
        "fig-silo-silo_dry",
        "fig-chute-series",
        "fig-side-verify-full_pipe",
        "fig-side-valid-chute_dry",
    ] {
        assert!(figures.iter().any(|i| i == f), "{f} not in {figures:?}");
    }
    report_browser::check_renders(&file, &figures, &[]);
}
