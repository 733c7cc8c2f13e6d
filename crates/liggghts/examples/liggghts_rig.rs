//! Runs one rig on one engine into a directory and prints the responses:
//! `cargo run -p demflow-liggghts --example liggghts_rig -- ENGINE RIG DIR [SETTINGS_JSON]`
//! with ENGINE `liggghts`, `liggghts:np=N` or `embedded`; `SEED=N` sets the seed, `MOIST=ED` runs moist,
//! `PARTICLE_SCALE=S` coarse-grains the iron-ore clump (default 2, the quick campaign's model, for
//! which the default quick preset is sized).

use demflow_engine_api::{
    Engine, FillRequest, MaterialState, NoProgress, ParticleModel, SimRequest,
};

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let (engine, rig, dir) = (
        a[0].as_str(),
        a[1].as_str(),
        std::path::PathBuf::from(&a[2]),
    );
    let settings: serde_json::Value = a
        .get(3)
        .map(|s| serde_json::from_str(s).expect("settings JSON"))
        .unwrap_or(serde_json::json!({"preset": "quick"}));
    let e: Box<dyn Engine> = match engine.split_once(':') {
        _ if engine == "embedded" => Box::new(demflow_rigs::EmbeddedEngine::new()),
        Some(("liggghts", arg)) => {
            Box::new(demflow_liggghts::LiggghtsEngine::from_arg(Some(arg)).expect("engine"))
        }
        _ => Box::new(demflow_liggghts::LiggghtsEngine::new()),
    };
    let params: demflow_engine_api::ParamSet = [
        ("E_particle", 1e7),
        ("E_wall", 1e7),
        ("nu_particle", 0.25),
        ("nu_wall", 0.37),
        ("e_pp", 0.61),
        ("e_pw", 0.56),
        ("mu_pw_s", 0.47),
        ("mu_pw_r", 0.1),
        ("mu_pp_s", 0.73),
        ("mu_pp_r", 0.28),
        ("rho_p", 3609.0),
        ("ed_a", 0.0),
        ("ed_c", 0.0),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    // `MOIST=ED` runs moist with ED_a = ED_c = ED [J/m³].
    let moist: Option<f64> = std::env::var("MOIST").ok().and_then(|s| s.parse().ok());
    let mut params = params;
    if let Some(ed) = moist {
        params.insert("ed_a".into(), ed);
        params.insert("ed_c".into(), ed);
    }
    let particle = ParticleModel::iron_ore_clump().with_scale(
        std::env::var("PARTICLE_SCALE")
            .ok()
            .map_or(2.0, |s| s.parse().expect("PARTICLE_SCALE: a number")),
    );
    let state = if moist.is_some() {
        MaterialState::Moist
    } else {
        MaterialState::Dry
    };
    let t = std::time::Instant::now();
    let fill = e.fill_for(rig, &settings, state);
    let fill_dir = dir.join("fill");
    if let Some(spec) = &fill
        && !fill_dir.join("fill.json").exists()
    {
        std::fs::create_dir_all(&fill_dir).unwrap();
        let req = FillRequest {
            threads: 1,
            fill: spec.clone(),
            params: params.clone(),
            material_state: state,
            particle: particle.clone(),
            seed: seed(),
            checkpoint: None,
        };
        e.run_fill(&req, &fill_dir, &NoProgress)
            .unwrap_or_else(|err| panic!("fill: {err}"));
        println!("fill: {:.1} s", t.elapsed().as_secs_f64());
    }
    let req = SimRequest {
        threads: 1,
        rig: rig.into(),
        settings,
        params,
        material_state: state,
        particle: particle.clone(),
        seed: seed(),
        design_point: Default::default(),
        checkpoint: None,
    };
    let out = e
        .run(
            &req,
            fill.as_ref().map(|_| fill_dir.as_path()),
            &dir.join("run"),
            &NoProgress,
        )
        .unwrap_or_else(|err| panic!("run: {err}"));
    println!(
        "{rig} on {engine}: {:?} in {:.1} s",
        out.responses,
        t.elapsed().as_secs_f64()
    );
    println!("{}", serde_json::to_string(&out.details).unwrap());
}

/// The run seed: `$SEED` or 1.
fn seed() -> u64 {
    std::env::var("SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1)
}
