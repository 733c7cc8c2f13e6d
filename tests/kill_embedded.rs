//! SIGKILL on the embedded engine (issue #16): a tiny wall-friction stage
//! (a shared ring fill, three shear simulations, the fit) is killed at 20
//! seeded random moments, each time resumed; then it is run to the end.
//! The parameters must equal those of an uninterrupted run bit for bit, and
//! no kill may leave a partial entry visible in `objects/`.
//!
//! The rig is shrunk through the campaign's rig settings (ring at 0.3 scale,
//! ×1.5 particles, ~60 clumps, two loads, a 0.5 mm shear window) so that
//! each simulation takes ~0.1 s of CPU: the values are meaningless as
//! physics (the 20° target lies inside the 10–24° this tiny ring gives over
//! the design), which does not matter here: what is tested is that
//! interruption changes nothing.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::*;

const CAMPAIGN: &str = r#"
campaign: kill-embedded
engine: embedded
seed: 10007
particle:
  scale: 1.5
  spheres:
    - {center: [0.0, 0.0, 0.0], radius: 1.5e-3}
    - {center: [2.0e-3, 0.0, 0.0], radius: 0.5e-3}
lab: {}
parameters:
  E_particle:  {literature: 1.0e7}
  E_wall:      {literature: 1.0e7}
  nu_particle: {literature: 0.24}
  nu_wall:     {literature: 0.37}
  e_pp:        {literature: 0.61}
  e_pw:        {literature: 0.56}
  mu_pw_r:     {literature: 0.1}
  mu_pw_s:     {stage: wall_friction}
  mu_pp_s:     {literature: 0.5}
  mu_pp_r:     {literature: 0.5}
  rho_p:       {literature: 3609}
  ed_a:        {literature: 0}
  ed_c:        {literature: 0}
rigs:
  wall_shear: {preset: quick, RIG_SETTINGS}
stages:
  - name: wall_friction
    calibrates: [mu_pw_s]
    material: dry
    design: {levels: [0.2, 0.5, 0.9]}
    responses:
      - {rig: wall_shear, response: wall_friction_angle, target: {value: 20, uncertainty: 1.0}}
    fit: {order: 1}
"#;

/// Rig settings that make the ring fill and each shear run take well under
/// a second (see the module docs).
const RIG_SETTINGS: &str = "scale: 0.3, ring_depth_mm: 30.0, fill_settle_ke_per_clump: 3.0e-11, fill_max_time: 0.1, compress_time: 0.01, \
     shear_speed: 0.06, load_count: 2, window_from_mm: 0.5, window_to_mm: 1.0, shear_extra_mm: 0.1";

#[test]
fn embedded_stage_killed_twenty_times_gives_the_uninterrupted_parameters() {
    let ws = tempfile::tempdir().unwrap();
    let yaml = CAMPAIGN.replace("RIG_SETTINGS", RIG_SETTINGS);
    let campaign = ws.path().join("kill.yaml");
    std::fs::write(&campaign, yaml).unwrap();
    let c = campaign.to_str().unwrap();
    let demflow = |cache: &Path, args: &[&str]| {
        Command::new(bin())
            .args(args)
            .current_dir(ws.path())
            .env("DEMFLOW_CACHE", cache)
            .output()
            .unwrap()
    };

    // The uninterrupted reference, timed to place the kills.
    let reference = ws.path().join("reference");
    let t0 = Instant::now();
    let r = demflow(&reference, &["run", c, "--jobs", "2"]);
    let total = t0.elapsed();
    assert!(r.status.success(), "reference run: {}", stderr(&r));
    let want = demflow(&reference, &["params", c, "--json"]);
    assert!(want.status.success(), "{}", stderr(&want));

    let cache = ws.path().join("killed");
    let mut rng = Lcg(20161217);
    let mut kills = 0;
    let mut mid_node = 0;
    let mut finished_early = 0;
    while kills < 20 {
        let mut child = Command::new(bin())
            .args(["run", c, "--jobs", "2"])
            .current_dir(ws.path())
            .env("DEMFLOW_CACHE", &cache)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        // Anywhere in the span of a whole run: early kills land in the fill,
        // later ones in a simulation or its commit (resumed runs skip what
        // is done, so some attempts finish before their kill).
        let delay = total.mul_f64(rng.unit());
        std::thread::sleep(delay);
        let busy = std::fs::read_dir(cache.join("tmp"))
            .map(|d| d.count() > 0)
            .unwrap_or(false);
        if child.try_wait().unwrap().is_some() {
            finished_early += 1;
            // Nothing left to kill: start over from an empty cache so that
            // every kill interrupts real work.
            std::fs::remove_dir_all(&cache).unwrap();
            assert!(finished_early < 40, "runs keep finishing before the kill");
            continue;
        }
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        kills += 1;
        mid_node += busy as usize;
        assert_eq!(
            scan_objects(&cache).1,
            0,
            "kill {kills} (after {delay:?}) left a partial entry in objects/"
        );
    }
    let t = Instant::now();
    let done = demflow(&cache, &["run", c, "--jobs", "2"]);
    assert!(done.status.success(), "resume: {}", stderr(&done));
    assert!(t.elapsed() < Duration::from_secs(120));
    assert_eq!(scan_objects(&cache).1, 0);
    let got = demflow(&cache, &["params", c, "--json"]);
    assert_eq!(
        String::from_utf8_lossy(&got.stdout),
        String::from_utf8_lossy(&want.stdout),
        "parameters after 20 kills differ from the uninterrupted run's"
    );
    let v = demflow(&cache, &["cache", "verify"]);
    assert!(v.status.success(), "{}", String::from_utf8_lossy(&v.stdout));
    // Most kills should land while a node was being computed (a work
    // directory in tmp/); report it so a change that makes runs too fast
    // for the kills to matter is visible.
    eprintln!(
        "20 kills, {mid_node} with a node in progress, {finished_early} runs finished before their kill; reference run {total:?}"
    );
    assert!(
        mid_node >= 10,
        "only {mid_node} of 20 kills hit a node in progress"
    );
}

/// The same stage with a checkpoint every 40 steps (issue #13): kills now
/// land mostly inside a simulation that has checkpointed, and the next run
/// resumes it from its work area (`work/<key>/checkpoint`) instead of from
/// zero. The parameters must still equal the uninterrupted run's bit for
/// bit, some attempts must have resumed a simulation, and no work area may
/// outlive its committed entry.
#[test]
fn checkpointed_stage_killed_and_resumed_gives_the_uninterrupted_parameters() {
    let ws = tempfile::tempdir().unwrap();
    let yaml = CAMPAIGN.replace("RIG_SETTINGS", RIG_SETTINGS);
    let campaign = ws.path().join("kill.yaml");
    std::fs::write(&campaign, yaml).unwrap();
    let c = campaign.to_str().unwrap();
    let run = |cache: &Path, args: &[&str]| {
        Command::new(bin())
            .args(args)
            .current_dir(ws.path())
            .env("DEMFLOW_CACHE", cache)
            .env("DEMFLOW_CHECKPOINT_EVERY_STEPS", "40")
            .output()
            .unwrap()
    };
    let reference = ws.path().join("reference");
    let t0 = Instant::now();
    let r = run(&reference, &["run", c, "--jobs", "1"]);
    let total = t0.elapsed();
    assert!(r.status.success(), "reference run: {}", stderr(&r));
    let want = run(&reference, &["params", c, "--json"]);
    let cache = ws.path().join("killed");
    let mut rng = Lcg(13);
    let (mut kills, mut resumed, mut shown) = (0, 0, 0);
    for n in 0..40 {
        let log = ws.path().join(format!("stderr-{n}"));
        let mut child = Command::new(bin())
            .args(["run", c, "--jobs", "1"])
            .current_dir(ws.path())
            .env("DEMFLOW_CACHE", &cache)
            .env("DEMFLOW_CHECKPOINT_EVERY_STEPS", "40")
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap();
        // 8–23 % of a whole run: each attempt gets some way into the
        // stage before it dies, and it takes several to finish.
        std::thread::sleep(total.mul_f64(0.08 + 0.15 * rng.unit()));
        let finished = child.try_wait().unwrap().is_some();
        if !finished {
            child.kill().unwrap(); // SIGKILL
            kills += 1;
        }
        child.wait().unwrap();
        resumed += std::fs::read_to_string(&log)
            .unwrap()
            .matches("resuming from the checkpoint")
            .count();
        // `plan` between attempts shows how far each checkpointed run got.
        if !finished {
            let p = run(&cache, &["plan", c, "--json"]);
            assert!(p.status.success(), "plan: {}", stderr(&p));
            let v: serde_json::Value = serde_json::from_slice(&p.stdout).unwrap();
            for n in v["nodes"].as_array().unwrap() {
                let ck = &n["checkpoint"];
                if !ck.is_null() {
                    assert_eq!(n["will_run"], true, "{n}");
                    assert!(ck["phases_done"].as_u64().is_some(), "{ck}");
                    shown += 1;
                }
            }
        }
        if finished || kills == 8 {
            break;
        }
    }
    let done = run(&cache, &["run", c, "--jobs", "1"]);
    assert!(done.status.success(), "resume: {}", stderr(&done));
    let got = run(&cache, &["params", c, "--json"]);
    assert_eq!(
        String::from_utf8_lossy(&got.stdout),
        String::from_utf8_lossy(&want.stdout),
        "parameters after {kills} kills differ from the uninterrupted run's"
    );
    assert!(
        kills >= 4 && resumed >= 2,
        "{kills} kills, {resumed} simulations resumed from a checkpoint"
    );
    // Every resume found a checkpoint that the `plan` before it listed.
    assert!(
        shown >= 1,
        "{resumed} resumes but `plan` showed no checkpoint between the attempts"
    );
    let left = std::fs::read_dir(cache.join("work"))
        .map(|d| d.count())
        .unwrap_or(0);
    assert_eq!(left, 0, "work areas left after every entry was committed");
}
