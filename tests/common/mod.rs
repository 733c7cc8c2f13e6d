//! Helpers shared by the CLI integration tests: a temp copy of the iron-ore
//! campaign, the demflow binary, and SYNTHETIC import results.
//!
//! The import files are generated here from smooth, known functions of the
//! design variables (plus a small deterministic wobble so the fits have
//! residuals). They are NOT DEM results: they only exercise the pipeline.
//! Knowing the functions lets the tests check the calibrated values.

#![allow(dead_code)]

pub mod in_process;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Path of the built CLI.
pub fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_demflow"))
}

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A temp dir holding `iron-ore.yaml`, `lab/iron-ore/*.csv` and a `cache/`.
pub struct Workspace {
    pub dir: tempfile::TempDir,
}

impl Workspace {
    pub fn new() -> Workspace {
        let dir = tempfile::tempdir().unwrap();
        std::fs::copy(
            root().join("pipelines/iron-ore.yaml"),
            dir.path().join("iron-ore.yaml"),
        )
        .unwrap();
        let lab = dir.path().join("lab/iron-ore");
        std::fs::create_dir_all(&lab).unwrap();
        for e in std::fs::read_dir(root().join("pipelines/lab/iron-ore")).unwrap() {
            let e = e.unwrap();
            std::fs::copy(e.path(), lab.join(e.file_name())).unwrap();
        }
        Workspace { dir }
    }

    pub fn path(&self, rel: &str) -> PathBuf {
        self.dir.path().join(rel)
    }

    pub fn campaign(&self) -> PathBuf {
        self.path("iron-ore.yaml")
    }

    pub fn cache(&self) -> PathBuf {
        self.path("cache")
    }

    /// Run demflow with `args`, the workspace cache, in the workspace dir.
    pub fn demflow(&self, args: &[&str]) -> Output {
        self.demflow_env(args, &[])
    }

    /// Starts demflow in the background (output discarded), e.g. a run to
    /// kill or to race.
    pub fn spawn_env(&self, args: &[&str], env: &[(&str, &str)]) -> std::process::Child {
        let mut c = Command::new(bin());
        c.args(args)
            .current_dir(self.dir.path())
            .env("DEMFLOW_CACHE", self.cache())
            .env_remove("DEMFLOW_IMPORT_DELAY_MS")
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null());
        for (k, v) in env {
            c.env(k, v);
        }
        c.spawn().unwrap()
    }

    pub fn demflow_env(&self, args: &[&str], env: &[(&str, &str)]) -> Output {
        let mut c = Command::new(bin());
        c.args(args)
            .current_dir(self.dir.path())
            .env("DEMFLOW_CACHE", self.cache())
            .env_remove("DEMFLOW_IMPORT_DELAY_MS");
        for (k, v) in env {
            c.env(k, v);
        }
        c.output().unwrap()
    }

    /// Write the synthetic import file; `full` adds verification,
    /// sensitivity and validation rows.
    pub fn write_import(&self, name: &str, full: bool) -> PathBuf {
        let p = self.path(name);
        std::fs::write(&p, synthetic_import(full)).unwrap();
        p
    }
}

/// Deterministic wobble in [-1, 1] so fits are not exact.
pub fn wobble(i: usize) -> f64 {
    ((i as f64) * 1.7 + 0.3).sin()
}

/// Known response functions (synthetic, smooth).
pub fn wall_friction_angle(mu: f64) -> f64 {
    8.0 + 30.0 * mu - 8.0 * mu * mu
}
pub fn full_pipe_angle(s: f64, r: f64) -> f64 {
    24.0 + 14.0 * s + 8.0 * r - 4.0 * s * s - 2.0 * r * r + s * r
}
pub fn split_pipe_angle(s: f64, r: f64) -> f64 {
    12.0 + 6.0 * s + 10.0 * r - 2.0 * s * s - 3.0 * r * r + 0.5 * s * r
}
pub fn bulk_density(rho: f64) -> f64 {
    0.52 * rho
}
pub fn sliding_angle(ed_a: f64) -> f64 {
    25.0 + 5e-4 * ed_a
}
pub fn moist_split_angle(ed_c: f64) -> f64 {
    18.0 + 5e-5 * ed_c
}

pub const WALL_LEVELS: [f64; 4] = [0.2, 0.4, 0.6, 0.9];
pub const CCD: [[f64; 2]; 9] = [
    [0.18, 0.60],
    [0.30, 0.30],
    [0.30, 0.90],
    [0.60, 0.18],
    [0.60, 0.60],
    [0.60, 1.00],
    [0.90, 0.30],
    [0.90, 0.90],
    [1.00, 0.60],
];
pub const RHO_LEVELS: [f64; 4] = [2000.0, 3000.0, 4000.0, 5000.0];
pub const EDA_LEVELS: [f64; 7] = [0.0, 5000.0, 10000.0, 15000.0, 20000.0, 25000.0, 30000.0];
pub const EDC_LEVELS: [f64; 7] = [
    75000.0, 100000.0, 125000.0, 150000.0, 175000.0, 200000.0, 225000.0,
];

/// The synthetic results CSV.
pub fn synthetic_import(full: bool) -> String {
    let mut s = String::from(
        "# SYNTHETIC results for tests: smooth known functions of the design variables\n\
         # (tests/common/mod.rs), not DEM results.\n\
         rig,material,settings.container,mu_pw_s,mu_pp_s,mu_pp_r,mu_pw_r,e_pp,e_pw,rho_p,ed_a,ed_c,\
         wall_friction_angle,repose_angle,bulk_density,sliding_angle,drained_angle,poured_angle,mass_flow_rate,remaining_mass\n",
    );
    let mut i = 0;
    let mut row = |s: &mut String,
                   rig: &str,
                   mat: &str,
                   cont: &str,
                   design: &[(&str, f64)],
                   resp: &[(&str, f64)]| {
        let cols = [
            "mu_pw_s", "mu_pp_s", "mu_pp_r", "mu_pw_r", "e_pp", "e_pw", "rho_p", "ed_a", "ed_c",
        ];
        let rcols = [
            "wall_friction_angle",
            "repose_angle",
            "bulk_density",
            "sliding_angle",
            "drained_angle",
            "poured_angle",
            "mass_flow_rate",
            "remaining_mass",
        ];
        write!(s, "{rig},{mat},{cont}").unwrap();
        for c in cols {
            s.push(',');
            if let Some((_, v)) = design.iter().find(|(k, _)| *k == c) {
                write!(s, "{v}").unwrap();
            }
        }
        for c in rcols {
            s.push(',');
            if let Some((_, v)) = resp.iter().find(|(k, _)| *k == c) {
                write!(s, "{v}").unwrap();
            }
        }
        s.push('\n');
        i += 1;
        i
    };
    for (k, mu) in WALL_LEVELS.iter().enumerate() {
        row(
            &mut s,
            "wall_shear",
            "",
            "",
            &[("mu_pw_s", *mu)],
            &[(
                "wall_friction_angle",
                wall_friction_angle(*mu) + 0.05 * wobble(k),
            )],
        );
    }
    for (k, [a, b]) in CCD.iter().enumerate() {
        row(
            &mut s,
            "full_pipe",
            "",
            "",
            &[("mu_pp_s", *a), ("mu_pp_r", *b)],
            &[(
                "repose_angle",
                full_pipe_angle(*a, *b) + 0.05 * wobble(10 + k),
            )],
        );
        row(
            &mut s,
            "split_pipe",
            "",
            "",
            &[("mu_pp_s", *a), ("mu_pp_r", *b)],
            &[(
                "repose_angle",
                split_pipe_angle(*a, *b) + 0.05 * wobble(20 + k),
            )],
        );
    }
    for (k, rho) in RHO_LEVELS.iter().enumerate() {
        row(
            &mut s,
            "bulk_density",
            "",
            "",
            &[("rho_p", *rho)],
            &[("bulk_density", bulk_density(*rho) + 2.0 * wobble(30 + k))],
        );
    }
    for (k, e) in EDA_LEVELS.iter().enumerate() {
        row(
            &mut s,
            "inclined_plane",
            "moist",
            "",
            &[("ed_a", *e)],
            &[("sliding_angle", sliding_angle(*e) + 0.1 * wobble(40 + k))],
        );
    }
    for (k, e) in EDC_LEVELS.iter().enumerate() {
        row(
            &mut s,
            "split_pipe",
            "moist",
            "",
            &[("ed_c", *e)],
            &[("repose_angle", moist_split_angle(*e) + 0.1 * wobble(50 + k))],
        );
    }
    if full {
        // Verification / sensitivity baselines / validation: no design columns.
        row(
            &mut s,
            "bulk_density",
            "dry",
            "",
            &[],
            &[("bulk_density", 1830.0)],
        );
        row(
            &mut s,
            "bulk_density",
            "dry",
            "large",
            &[],
            &[("bulk_density", 1902.0)],
        );
        row(
            &mut s,
            "wall_shear",
            "dry",
            "",
            &[],
            &[("wall_friction_angle", 23.6)],
        );
        row(
            &mut s,
            "full_pipe",
            "dry",
            "",
            &[],
            &[("repose_angle", 35.8)],
        );
        row(
            &mut s,
            "split_pipe",
            "dry",
            "",
            &[],
            &[("repose_angle", 21.1)],
        );
        row(
            &mut s,
            "split_pipe",
            "moist",
            "",
            &[],
            &[("repose_angle", 25.2)],
        );
        row(
            &mut s,
            "double_cell",
            "dry",
            "",
            &[],
            &[("drained_angle", 40.0), ("poured_angle", 28.5)],
        );
        row(&mut s, "silo", "dry", "", &[], &[("mass_flow_rate", 1.12)]);
        row(
            &mut s,
            "silo",
            "moist",
            "",
            &[],
            &[("mass_flow_rate", 0.95)],
        );
        row(&mut s, "chute", "dry", "", &[], &[("remaining_mass", 0.74)]);
        row(
            &mut s,
            "chute",
            "moist",
            "",
            &[],
            &[("remaining_mass", 1.02)],
        );
        // One-at-a-time runs: a few percent off the baseline per parameter.
        type Sweep<'a> = (&'a str, &'a str, f64, &'a [(&'a str, &'a [f64])]);
        let sens: [Sweep; 6] = [
            (
                "bulk_density",
                "bulk_density",
                1830.0,
                &[
                    ("mu_pp_s", &[0.1, 1.0]),
                    ("mu_pp_r", &[0.1, 1.0]),
                    ("mu_pw_s", &[0.1, 1.0]),
                    ("mu_pw_r", &[0.1, 1.0]),
                    ("e_pp", &[0.1, 1.0]),
                    ("e_pw", &[0.1, 1.0]),
                ],
            ),
            (
                "wall_shear",
                "wall_friction_angle",
                23.6,
                &[("mu_pw_r", &[0.2, 0.4, 0.6, 0.9])],
            ),
            (
                "full_pipe",
                "repose_angle",
                35.8,
                &[
                    ("e_pp", &[0.1, 1.0]),
                    ("mu_pw_s", &[0.1]),
                    ("rho_p", &[2000.0, 5000.0]),
                ],
            ),
            (
                "split_pipe",
                "repose_angle",
                21.1,
                &[
                    ("e_pp", &[0.1, 1.0]),
                    ("mu_pw_s", &[0.1]),
                    ("rho_p", &[2000.0, 5000.0]),
                ],
            ),
            (
                "silo",
                "mass_flow_rate",
                1.12,
                &[
                    ("mu_pp_s", &[0.1]),
                    ("mu_pp_r", &[0.1]),
                    ("mu_pw_s", &[0.1]),
                    ("e_pp", &[0.1]),
                    ("e_pw", &[0.1]),
                ],
            ),
            (
                "chute",
                "remaining_mass",
                0.74,
                &[
                    ("mu_pp_s", &[0.1]),
                    ("mu_pp_r", &[0.1]),
                    ("mu_pw_s", &[0.1]),
                    ("mu_pw_r", &[0.05]),
                    ("e_pp", &[0.1]),
                    ("e_pw", &[0.1]),
                ],
            ),
        ];
        for (rig, resp, base, vary) in sens {
            let mut j = 0;
            for (p, values) in vary {
                for v in *values {
                    // ±1 %, ±2 %, ... alternating: distinct, plausible deviations.
                    j += 1;
                    let sign = if j % 2 == 0 { 1.0 } else { -1.0 };
                    let y = base * (1.0 + sign * 0.01 * j as f64);
                    row(&mut s, rig, "dry", "", &[(p, *v)], &[(resp, y)]);
                }
            }
        }
    }
    s
}

/// stdout as JSON, with stderr in the panic message.
pub fn json(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "demflow failed ({}):\nstdout: {}\nstderr: {}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&out.stdout)))
}

pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Replace `from` by `to` in a file (exactly once).
pub fn edit(path: &Path, from: &str, to: &str) {
    let text = std::fs::read_to_string(path).unwrap();
    assert_eq!(
        text.matches(from).count(),
        1,
        "`{from}` must occur once in {}",
        path.display()
    );
    std::fs::write(path, text.replace(from, to)).unwrap();
}

/// The node `id` of a `plan --json` output.
pub fn plan_node<'a>(plan: &'a serde_json::Value, id: &str) -> &'a serde_json::Value {
    plan["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["id"] == id)
        .unwrap_or_else(|| panic!("no node {id}"))
}

/// (complete simulation entries, entries lacking `output.json` or
/// `meta.json`) under a cache's `objects/`.
pub fn scan_objects(cache: &Path) -> (usize, usize) {
    let mut sims = 0;
    let mut partial = 0;
    let Ok(shards) = std::fs::read_dir(cache.join("objects")) else {
        return (0, 0);
    };
    for shard in shards.flatten() {
        let Ok(entries) = std::fs::read_dir(shard.path()) else {
            continue;
        };
        for entry in entries.flatten() {
            let (out, meta) = (
                entry.path().join("output.json"),
                entry.path().join("meta.json"),
            );
            if !(out.is_file() && meta.is_file()) {
                partial += 1;
                continue;
            }
            // Read while a run may be committing: only parseable metadata counts.
            if let Ok(b) = std::fs::read(meta)
                && let Ok(m) = serde_json::from_slice::<serde_json::Value>(&b)
                && m["kind"] == "sim"
            {
                sims += 1;
            }
        }
    }
    (sims, partial)
}

/// A tiny seeded generator, so that "random" faults are reproducible
/// without a dependency.
pub struct Lcg(pub u64);

impl Lcg {
    pub fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0 >> 11
    }
    /// Uniform in [0, n).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        self.next() as f64 / (1u64 << 53) as f64
    }
}

/// Seed noise of the moist split pipe in [`noisy_cohesion_import`] (deg).
pub const COHESION_NOISE: f64 = 2.0;

/// ED_c points with a result row in [`noisy_cohesion_import`]: the
/// campaign's levels and the sequential design's candidate grid (1/20 of
/// the design range, 75–225 kJ/m³).
pub fn cohesion_points() -> Vec<f64> {
    let mut v: Vec<f64> = EDC_LEVELS.to_vec();
    for i in 0..=20 {
        let x = if i == 20 {
            225000.0
        } else {
            75000.0 + i as f64 * (225000.0 - 75000.0) / 20.0
        };
        if !v.iter().any(|y| (y - x).abs() < 1e-6) {
            v.push(x);
        }
    }
    v
}

/// [`synthetic_import`] whose cohesion rows carry seeded noise of
/// [`COHESION_NOISE`] (a `noise.repose_angle` column), at every point of
/// [`cohesion_points`], so replicates and new round points have answers.
pub fn noisy_cohesion_import(full: bool) -> String {
    let base = synthetic_import(full);
    let mut out = String::new();
    for line in base.lines() {
        if line.starts_with('#') {
            out.push_str(line);
            out.push('\n');
        } else if line.starts_with("rig,") {
            out.push_str(line);
            out.push_str(",noise.repose_angle\n");
        } else {
            // Drop the noiseless cohesion rows (moist split pipe with ed_c).
            let cols: Vec<&str> = line.split(',').collect();
            if cols[0] == "split_pipe" && cols[1] == "moist" && !cols[11].is_empty() {
                continue;
            }
            out.push_str(line);
            out.push_str(",\n");
        }
    }
    for x in cohesion_points() {
        writeln!(
            out,
            "split_pipe,moist,,,,,,,,,,{x},,{},,,,,,,{COHESION_NOISE}",
            moist_split_angle(x)
        )
        .unwrap();
    }
    out
}
