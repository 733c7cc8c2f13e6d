//! The executor gives a simulation more threads when cores are free; that
//! must not change anything it computes. A tiny split pipe (pipe scale
//! 0.45 at particle scale 2: ~400 clumps, ~800 spheres, enough for the
//! engine's parallel passes to split the work) is filled and run on 1 and
//! on 2 threads: the responses, every detail (phase times and step
//! counts) and the final particle snapshot must be identical, bit for bit,
//! and the work counters of the cost record equal.

#[allow(dead_code)]
mod common;

use demflow_engine_api::MaterialState;
use serde_json::json;

#[test]
fn one_and_two_threads_give_bitwise_identical_results() {
    let s = json!({"preset": "quick", "scale": 0.45, "settle_time": 0.3});
    let p = common::params(&[]);
    let dir = tempfile::tempdir().unwrap();
    let run = |threads: usize| {
        let fill = common::fill_threads(
            "split_pipe",
            &s,
            &p,
            MaterialState::Dry,
            dir.path(),
            threads,
        );
        let out = common::run_from_threads(
            "split_pipe",
            &s,
            &p,
            MaterialState::Dry,
            fill.as_deref(),
            dir.path(),
            &format!("t{threads}"),
            threads,
        );
        let vtk = std::fs::read(
            dir.path()
                .join(format!("out-split_pipe-t{threads}/particles_final.vtk")),
        )
        .unwrap();
        let state = std::fs::read(fill.unwrap().join("state.json")).unwrap();
        (out, vtk, state)
    };
    let (a, vtk_a, fill_a) = run(1);
    let (b, vtk_b, fill_b) = run(2);
    assert!(
        fill_a == fill_b,
        "the fill states differ between 1 and 2 threads"
    );
    assert_eq!(a.responses, b.responses);
    assert_eq!(a.details, b.details);
    assert!(vtk_a == vtk_b, "the final snapshots differ");
    assert_eq!((a.stats.threads, b.stats.threads), (1, 2));
    assert!(
        a.stats.steps > 0 && a.stats.spheres_max > 100,
        "{:?}",
        a.stats
    );
    assert_eq!(a.stats.steps, b.stats.steps);
    assert_eq!(a.stats.sphere_steps_mesh, b.stats.sphere_steps_mesh);
}
