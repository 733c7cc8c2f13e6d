//! Engine selection (`--engine NAME[:ARG]`) and the `import` engine.
//!
//! The `import` engine answers simulation requests from a CSV of results
//! computed elsewhere (LIGGGHTS, EDEM, a colleague):
//!
//! - column `rig` (required): canonical rig name;
//! - design-variable columns named by canonical parameter (`mu_pp_s`, `ed_c`, ...);
//! - response columns named by canonical response (`repose_angle`, ...);
//! - optional column `material` (`dry` / `moist`): when a row gives it, it
//!   must equal the request's material state;
//! - optional columns `settings.<path>` (dotted path into the rig settings,
//!   e.g. `settings.container`): the row's text must equal the request's
//!   setting (strings as they are, numbers and booleans in JSON form); an
//!   empty cell matches a request *without* that setting. This tells apart
//!   runs of one rig that differ only in settings (small and large bulk
//!   density containers);
//! - optional columns `noise.<response>` (a standard deviation in the
//!   response's unit): the answer is the row's value plus seeded Gaussian
//!   noise, σ·z with z a standard normal drawn from a hash of the request's
//!   seed, rig, material, design point and response. Replicates (different
//!   seeds) then scatter like simulations do, and every answer is still a
//!   pure function of the request (so caching holds); an empty cell means
//!   no noise;
//! - optional column `seed`: when a row gives it, the row matches only a
//!   request with that seed (replicates of one point computed elsewhere, or
//!   exported by `demflow export`); an empty cell matches any seed;
//! - columns `info.<anything>`: ignored (notes, provenance; `demflow
//!   export` writes the node, stage, key, cost and non-design parameter
//!   values there);
//! - `#` at the start of a line makes it a comment.
//!
//! A row matches a request when the rig is equal, the row's non-empty
//! parameter columns are exactly the request's design variables, and each
//! value agrees within a relative tolerance of 1e-9 (|a−b| ≤ 1e-9·max(|a|,|b|,1e-12)):
//! tight enough that no two distinct design levels of a campaign collide,
//! loose enough to survive a decimal round trip through another tool.
//! Verification and validation runs have no design variables, so they match
//! rows whose parameter columns are all empty; a sensitivity run matches on
//! its varied parameter. No match, or more than one, is an error naming the
//! rig and the point.
//!
//!
//! Settings are checked against the rig schemas (the rig definitions
//! `rigs/*.yaml`, through [`Engine::rig_schema`] of the embedded engine), as
//! for every engine: a `settings.<name>` column must name a setting of the
//! rigs it is filled in for (`settings.<map>.<param>` for a parameter map),
//! every cell must be a valid value of it, and a campaign setting (other than
//! `preset`) that the file has no column for is an error, since the file
//! could not tell runs with it from runs without it.
//!
//! Test hook: `DEMFLOW_IMPORT_DELAY_MS=N` (a whole number) makes every `run`
//! sleep N milliseconds, so tests can kill a run midway; any other value is
//! an error.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use demflow_engine_api::{
    Engine, EngineError, MaterialState, PARAMETERS, ProgressSink, RESPONSES, RigSchema,
    SettingKind, SimOutput, SimRequest,
};

/// Relative tolerance of design-value matching (see module docs).
pub const MATCH_RTOL: f64 = 1e-9;

/// Build the engine named by `spec` (`embedded`, `liggghts[:np=N]`, `import:FILE`). Relative
/// import paths are resolved against `base`.
pub fn make_engine(spec: &str, base: &Path) -> Result<Box<dyn Engine>, EngineError> {
    make_engine_with_rigs(spec, base, &[])
}

/// The same, with rig files outside the build that the engine runs besides
/// the built-in rigs (`demflow rig --rig-file`).
pub fn make_engine_with_rigs(
    spec: &str,
    base: &Path,
    rig_files: &[demflow_rigs::RigFile],
) -> Result<Box<dyn Engine>, EngineError> {
    let (name, arg) = match spec.split_once(':') {
        Some((n, a)) => (n, Some(a)),
        None => (spec, None),
    };
    if !rig_files.is_empty() && !matches!(name, "embedded" | "liggghts") {
        return Err(EngineError::Unavailable {
            engine: spec.into(),
            reason: "rig files run on the embedded and liggghts engines".into(),
        });
    }
    match (name, arg) {
        ("embedded", None) => Ok(Box::new(
            rig_files
                .iter()
                .cloned()
                .fold(demflow_rigs::EmbeddedEngine::new(), |e, f| {
                    e.with_rig_file(f)
                }),
        )),
        ("liggghts", arg) => Ok(Box::new(
            demflow_liggghts::LiggghtsEngine::from_arg(arg)?.with_rig_files(rig_files.to_vec()),
        )),
        ("import", Some(file)) if !file.is_empty() => {
            let path = base.join(file);
            // The rigs are the embedded engine's definitions: one schema for
            // every engine, taken through the engine API.
            let schemas = rig_schemas(&demflow_rigs::EmbeddedEngine::new())?;
            Ok(Box::new(ImportEngine::from_file(&path, schemas)?))
        }
        ("import", _) => Err(EngineError::Unavailable {
            engine: "import".into(),
            reason: "give the results file: --engine import:FILE.csv".into(),
        }),
        _ => Err(EngineError::Unavailable {
            engine: spec.into(),
            reason: "unknown engine; known: embedded, liggghts[:np=N], import:FILE".into(),
        }),
    }
}

/// Every canonical rig's schema as `engine` declares it.
pub fn rig_schemas(engine: &dyn Engine) -> Result<BTreeMap<String, RigSchema>, EngineError> {
    demflow_engine_api::RIGS
        .iter()
        .map(|r| Ok((r.to_string(), engine.rig_schema(r)?)))
        .collect()
}

/// The test hook's delay: unset is none, a whole number of milliseconds is
/// that delay, anything else an error (never silently ignored).
fn delay_from_env() -> Result<Option<std::time::Duration>, EngineError> {
    match std::env::var("DEMFLOW_IMPORT_DELAY_MS") {
        Err(std::env::VarError::NotPresent) => Ok(None),
        Ok(v) => v
            .trim()
            .parse::<u64>()
            .map(|ms| Some(std::time::Duration::from_millis(ms)))
            .map_err(|_| EngineError::Unavailable {
                engine: "import".into(),
                reason: format!(
                    "DEMFLOW_IMPORT_DELAY_MS=`{v}`: expected a whole number of milliseconds (or leave it unset)"
                ),
            }),
        Err(e) => Err(EngineError::Unavailable {
            engine: "import".into(),
            reason: format!("DEMFLOW_IMPORT_DELAY_MS: {e}"),
        }),
    }
}

/// Split `settings.<name>[.<param>]` and check it against the schemas: the
/// name is `preset` or a setting of some rig; a parameter-map setting takes
/// one canonical parameter after it, any other setting nothing.
fn check_setting_column(dotted: &str, schemas: &BTreeMap<String, RigSchema>) -> Result<(), String> {
    let (name, rest) = match dotted.split_once('.') {
        Some((n, r)) => (n, Some(r)),
        None => (dotted, None),
    };
    let kinds: Vec<&SettingKind> = schemas
        .values()
        .filter_map(|s| s.settings.get(name).map(|d| &d.kind))
        .collect();
    if name != "preset" && kinds.is_empty() {
        let all: BTreeSet<&str> = schemas
            .values()
            .flat_map(|s| s.settings.keys().map(String::as_str))
            .chain(["preset"])
            .collect();
        return Err(format!(
            "no rig has a setting `{name}`; rig settings are: {}",
            all.into_iter().collect::<Vec<_>>().join(", ")
        ));
    }
    let is_map = kinds.iter().any(|k| matches!(k, SettingKind::ParameterMap));
    match rest {
        None if is_map => Err(format!(
            "`{name}` is a map of parameter values: name one, e.g. `settings.{name}.mu_pp_s`"
        )),
        Some(p) if is_map && PARAMETERS.contains(&p) => Ok(()),
        Some(p) if is_map => Err(format!(
            "`{p}` is not a canonical parameter ({})",
            PARAMETERS.join(", ")
        )),
        Some(_) => Err(format!(
            "`{name}` has no parts: the column is `settings.{name}`"
        )),
        None => Ok(()),
    }
}

/// A cell of `settings.<dotted>` for a row of `schema`'s rig, as the JSON
/// value the campaign would give, checked against the schema.
fn check_setting_cell(schema: &RigSchema, dotted: &str, text: &str) -> Result<(), String> {
    let (name, param) = match dotted.split_once('.') {
        Some((n, p)) => (n, Some(p)),
        None => (dotted, None),
    };
    if name == "preset" {
        return schema
            .check_setting("preset", &serde_json::Value::String(text.into()))
            .map_err(|e| e.to_string());
    }
    let def = schema.settings.get(name).ok_or_else(|| {
        format!(
            "rig `{}` has no setting `{name}` (it has: {})",
            schema.rig,
            schema.setting_names()
        )
    })?;
    let number = || {
        text.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .map(serde_json::Value::from)
            .ok_or_else(|| format!("`{text}` is not a number"))
    };
    let value = match (&def.kind, param) {
        (SettingKind::Number { .. }, None) => number()?,
        (SettingKind::Bool, None) => match text {
            "true" => true.into(),
            "false" => false.into(),
            _ => return Err(format!("`{text}`: expected true or false")),
        },
        (SettingKind::Text { .. }, None) => serde_json::Value::String(text.into()),
        (SettingKind::ParameterMap, Some(p)) => serde_json::json!({ (p): number()? }),
        _ => {
            return Err(format!(
                "`settings.{dotted}` does not fit rig `{}`'s setting `{name}`",
                schema.rig
            ));
        }
    };
    schema
        .check_setting(name, &value)
        .map_err(|e| e.to_string())
}

/// Dotted paths of every leaf of a settings map (`fill_params.mu_pp_s`).
fn leaf_paths(v: &serde_json::Value, prefix: &str, out: &mut Vec<String>) {
    match v {
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                leaf_paths(x, &p, out);
            }
        }
        _ if !prefix.is_empty() => out.push(prefix.to_string()),
        _ => {}
    }
}

/// One parsed row of an import file.
#[derive(Debug, Clone)]
struct Row {
    line: usize,
    rig: String,
    material: Option<MaterialState>,
    design: BTreeMap<String, f64>,
    responses: BTreeMap<String, f64>,
    settings: BTreeMap<String, String>,
    noise: BTreeMap<String, f64>,
    /// The seed the row answers only, if it names one.
    seed: Option<u64>,
}

/// A standard normal drawn deterministically from the request and the
/// response name (Box–Muller on two uniforms from a blake3 hash).
fn seeded_normal(request: &SimRequest, response: &str) -> f64 {
    let mut h = blake3::Hasher::new();
    h.update(b"demflow-import-noise");
    h.update(&request.seed.to_le_bytes());
    h.update(request.rig.as_bytes());
    h.update(format_point(&request.design_point, request.material_state).as_bytes());
    h.update(response.as_bytes());
    let b = h.finalize();
    let u = |i: usize| {
        let v = u64::from_le_bytes(b.as_bytes()[8 * i..8 * i + 8].try_into().expect("8 bytes"));
        // (0, 1]: never 0, so ln(u) is finite.
        ((v >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    };
    (-2.0 * u(0).ln()).sqrt() * (2.0 * std::f64::consts::PI * u(1)).cos()
}

/// A setting as text for matching: strings as they are, other values in
/// JSON form, absent or null as "".
fn setting_text(settings: &serde_json::Value, dotted: &str) -> String {
    let pointer = format!("/{}", dotted.replace('.', "/"));
    match settings.pointer(&pointer) {
        None | Some(serde_json::Value::Null) => String::new(),
        Some(serde_json::Value::String(s)) => s.clone(),
        Some(other) => other.to_string(),
    }
}

/// Answers simulations from a results CSV (see module docs).
#[derive(Debug, Clone)]
pub struct ImportEngine {
    path: PathBuf,
    rows: Vec<Row>,
    version: String,
    delay: Option<std::time::Duration>,
    schemas: BTreeMap<String, RigSchema>,
    /// The `settings.<path>` columns, by path.
    setting_columns: BTreeSet<String>,
}

impl ImportEngine {
    /// Read and check a results file (read once: the version hashes the
    /// bytes that are parsed) against the rig `schemas`.
    pub fn from_file(
        path: &Path,
        schemas: BTreeMap<String, RigSchema>,
    ) -> Result<Self, EngineError> {
        let bytes = demflow_lab::read_input_file(path).map_err(|e| EngineError::Io {
            path: path.display().to_string(),
            source: match e {
                demflow_lab::InputFileError::Io(e) => e,
                other => std::io::Error::other(other.to_string()),
            },
        })?;
        let mut engine = Self::from_bytes(&bytes, path, schemas)?;
        engine.delay = delay_from_env()?;
        Ok(engine)
    }

    /// Parse and check a results file already read (`path` names it in
    /// messages); the test hook is not read.
    pub fn from_bytes(
        bytes: &[u8],
        path: &Path,
        schemas: BTreeMap<String, RigSchema>,
    ) -> Result<Self, EngineError> {
        // A bad results file makes the engine unusable as a whole.
        let bad = |line: usize, message: String| EngineError::Unavailable {
            engine: "import".into(),
            reason: format!("{}:{line}: {message}", path.display()),
        };
        let mut reader = csv::ReaderBuilder::new()
            .comment(Some(b'#'))
            .trim(csv::Trim::All)
            .from_reader(bytes);
        let headers = reader
            .headers()
            .map_err(|e| bad(1, format!("cannot read the header: {e}")))?
            .clone();
        let mut rig_col = None;
        let mut material_col = None;
        let mut seed_col = None;
        let mut columns = Vec::new();
        let mut settings_cols = Vec::new();
        let mut noise_cols = Vec::new();
        for (i, h) in headers.iter().enumerate() {
            if headers.iter().take(i).any(|x| x == h) {
                return Err(bad(1, format!("column `{h}` appears twice")));
            }
            if h == "rig" {
                rig_col = Some(i);
            } else if h == "material" {
                material_col = Some(i);
            } else if h == "seed" {
                seed_col = Some(i);
            } else if h.starts_with("info.") {
                // Notes for people, ignored here.
            } else if let Some(path) = h.strip_prefix("settings.") {
                check_setting_column(path, &schemas)
                    .map_err(|m| bad(1, format!("column `{h}`: {m}")))?;
                settings_cols.push((i, path.to_string()));
            } else if let Some(r) = h.strip_prefix("noise.") {
                if !RESPONSES.iter().any(|(name, _)| *name == r) {
                    return Err(bad(
                        1,
                        format!("column `{h}`: `{r}` is not a canonical response"),
                    ));
                }
                noise_cols.push((i, r.to_string()));
            } else if PARAMETERS.contains(&h) {
                columns.push((i, h.to_string(), true));
            } else if RESPONSES.iter().any(|(r, _)| *r == h) {
                columns.push((i, h.to_string(), false));
            } else {
                return Err(bad(
                    1,
                    format!(
                        "unknown column `{h}`: expected `rig`, `material`, `seed`, `settings.<path>`, `noise.<response>`, `info.<note>`, canonical parameters or canonical responses"
                    ),
                ));
            }
        }
        let rig_col = rig_col.ok_or_else(|| bad(1, "no `rig` column".into()))?;
        let mut rows = Vec::new();
        for record in reader.records() {
            let record = record.map_err(|e| {
                let line = e.position().map(|p| p.line() as usize).unwrap_or(0);
                bad(line, format!("malformed row: {e}"))
            })?;
            let line = record.position().map(|p| p.line() as usize).unwrap_or(0);
            let rig = record.get(rig_col).unwrap_or("").to_string();
            if !demflow_engine_api::RIGS.contains(&rig.as_str()) {
                return Err(bad(line, format!("unknown rig `{rig}`")));
            }
            let material = match material_col.and_then(|c| record.get(c)).unwrap_or("") {
                "" => None,
                "dry" => Some(MaterialState::Dry),
                "moist" => Some(MaterialState::Moist),
                other => {
                    return Err(bad(
                        line,
                        format!("material `{other}`: expected dry or moist"),
                    ));
                }
            };
            let seed = match seed_col.and_then(|c| record.get(c)).unwrap_or("") {
                "" => None,
                text => Some(text.parse::<u64>().map_err(|_| {
                    bad(
                        line,
                        format!("column `seed`: `{text}` is not a whole number >= 0"),
                    )
                })?),
            };
            let mut design = BTreeMap::new();
            let mut responses = BTreeMap::new();
            for (i, name, is_param) in &columns {
                let text = record.get(*i).unwrap_or("");
                if text.is_empty() {
                    continue;
                }
                let v: f64 = text
                    .parse()
                    .ok()
                    .filter(|v: &f64| v.is_finite())
                    .ok_or_else(|| {
                        bad(line, format!("column `{name}`: `{text}` is not a number"))
                    })?;
                if *is_param {
                    design.insert(name.clone(), v);
                } else {
                    responses.insert(name.clone(), v);
                }
            }
            let mut noise = BTreeMap::new();
            for (i, r) in &noise_cols {
                let text = record.get(*i).unwrap_or("");
                if text.is_empty() {
                    continue;
                }
                let v: f64 = text
                    .parse()
                    .ok()
                    .filter(|v: &f64| v.is_finite() && *v >= 0.0)
                    .ok_or_else(|| {
                        bad(
                            line,
                            format!(
                                "column `noise.{r}`: `{text}` is not a standard deviation >= 0"
                            ),
                        )
                    })?;
                noise.insert(r.clone(), v);
            }
            if let Some(r) = noise.keys().find(|r| !responses.contains_key(*r)) {
                return Err(bad(
                    line,
                    format!("column `noise.{r}` is filled but `{r}` is empty"),
                ));
            }
            let settings: BTreeMap<String, String> = settings_cols
                .iter()
                .map(|(i, path)| (path.clone(), record.get(*i).unwrap_or("").to_string()))
                .collect();
            if let Some(schema) = schemas.get(&rig) {
                for (path, text) in &settings {
                    if !text.is_empty() {
                        check_setting_cell(schema, path, text)
                            .map_err(|m| bad(line, format!("column `settings.{path}`: {m}")))?;
                    }
                }
            }
            rows.push(Row {
                line,
                rig,
                material,
                design,
                responses,
                settings,
                noise,
                seed,
            });
        }
        let version = format!("1+{}", &blake3::hash(bytes).to_hex()[..16]);
        let setting_columns = settings_cols.into_iter().map(|(_, p)| p).collect();
        Ok(ImportEngine {
            path: path.to_path_buf(),
            rows,
            version,
            delay: None,
            schemas,
            setting_columns,
        })
    }

    fn find(&self, request: &SimRequest) -> Result<&Row, EngineError> {
        let close = |a: f64, b: f64| (a - b).abs() <= MATCH_RTOL * a.abs().max(b.abs()).max(1e-12);
        let matches: Vec<&Row> = self
            .rows
            .iter()
            .filter(|r| r.rig == request.rig)
            .filter(|r| r.material.is_none_or(|m| m == request.material_state))
            .filter(|r| r.seed.is_none_or(|s| s == request.seed))
            .filter(|r| {
                r.settings
                    .iter()
                    .all(|(path, text)| setting_text(&request.settings, path) == *text)
            })
            .filter(|r| {
                r.design.len() == request.design_point.len()
                    && request
                        .design_point
                        .iter()
                        .all(|(k, v)| r.design.get(k).is_some_and(|x| close(*x, *v)))
            })
            .collect();
        let point = format_point(&request.design_point, request.material_state);
        match matches.as_slice() {
            [one] => Ok(one),
            [] => Err(EngineError::NoResult {
                rig: request.rig.clone(),
                point,
                message: format!(
                    "{} has no row for it (a row matches on `rig`, exactly these design columns filled in, and `material` and `seed` if given; this request's seed is {})",
                    self.path.display(),
                    request.seed
                ),
            }),
            many => Err(EngineError::NoResult {
                rig: request.rig.clone(),
                point,
                message: format!(
                    "{} has {} matching rows (lines {}); add a `material` or `seed` column or remove duplicates",
                    self.path.display(),
                    many.len(),
                    many.iter()
                        .map(|r| r.line.to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            }),
        }
    }
}

/// `mu_pp_s=0.3, mu_pp_r=0.9 (dry)`; `(no design variables, dry)`.
pub fn format_point(point: &BTreeMap<String, f64>, state: MaterialState) -> String {
    let state = match state {
        MaterialState::Dry => "dry",
        MaterialState::Moist => "moist",
    };
    if point.is_empty() {
        format!("(no design variables, {state})")
    } else {
        let parts: Vec<String> = point.iter().map(|(k, v)| format!("{k}={v}")).collect();
        format!("{} ({state})", parts.join(", "))
    }
}

impl Engine for ImportEngine {
    fn name(&self) -> &str {
        "import"
    }

    /// The file's content hash is part of the version: a changed results
    /// file must not be answered from results cached from the old one.
    fn version(&self) -> String {
        self.version.clone()
    }

    fn rig_schema(&self, rig: &str) -> Result<RigSchema, EngineError> {
        self.schemas
            .get(rig)
            .cloned()
            .ok_or_else(|| EngineError::UnknownRig {
                engine: "import".into(),
                rig: rig.into(),
                known: self.schemas.keys().cloned().collect::<Vec<_>>().join(", "),
            })
    }

    /// The schema's checks, plus: every setting the campaign gives (other
    /// than `preset`) has a column, so rows can be told apart by it.
    fn validate_settings(
        &self,
        rig: &str,
        settings: &serde_json::Value,
    ) -> Result<(), EngineError> {
        self.rig_schema(rig)?.check_settings(settings)?;
        let mut leaves = Vec::new();
        leaf_paths(settings, "", &mut leaves);
        for p in leaves {
            if p != "preset" && !self.setting_columns.contains(&p) {
                return Err(EngineError::InvalidSetting {
                    rig: rig.into(),
                    field: p.clone(),
                    message: format!(
                        "{} has no column `settings.{p}`, so it cannot tell runs with this setting from runs without it; add the column (empty for rows computed without it)",
                        self.path.display()
                    ),
                });
            }
        }
        Ok(())
    }

    fn run(
        &self,
        request: &SimRequest,
        _fill_dir: Option<&Path>,
        _out_dir: &Path,
        _progress: &dyn ProgressSink,
    ) -> Result<SimOutput, EngineError> {
        if let Some(d) = self.delay {
            std::thread::sleep(d);
        }
        let row = self.find(request)?;
        let mut responses = row.responses.clone();
        for (r, sigma) in &row.noise {
            if let Some(v) = responses.get_mut(r) {
                *v += sigma * seeded_normal(request, r);
            }
        }
        Ok(SimOutput {
            responses,
            details: serde_json::json!({ "import_file_line": row.line }),
            ..Default::default()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use demflow_engine_api::{NoProgress, ParticleModel};

    fn schemas() -> BTreeMap<String, RigSchema> {
        rig_schemas(&demflow_rigs::EmbeddedEngine::new()).unwrap()
    }

    fn request(rig: &str, point: &[(&str, f64)], state: MaterialState) -> SimRequest {
        SimRequest {
            threads: 1,
            rig: rig.into(),
            settings: serde_json::Value::Null,
            params: Default::default(),
            material_state: state,
            particle: ParticleModel::iron_ore_clump(),
            seed: 1,
            design_point: point.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
            checkpoint: None,
        }
    }

    const CSV: &str = "# synthetic\nrig,material,mu_pp_s,mu_pp_r,ed_c,repose_angle\n\
        split_pipe,,0.3,0.9,,20.5\n\
        split_pipe,moist,,,100000,24\n\
        split_pipe,dry,,,,21\n\
        split_pipe,moist,,,,25\n";

    #[test]
    fn matches_on_rig_design_and_material() {
        let e = ImportEngine::from_bytes(CSV.as_bytes(), Path::new("r.csv"), schemas()).unwrap();
        let run = |r: &SimRequest| {
            e.run(r, None, Path::new("."), &NoProgress)
                .map(|o| o.responses["repose_angle"])
        };
        assert_eq!(
            run(&request(
                "split_pipe",
                &[("mu_pp_s", 0.3), ("mu_pp_r", 0.9)],
                MaterialState::Dry
            ))
            .unwrap(),
            20.5
        );
        // 1e-12 relative off still matches; 1e-6 does not.
        assert_eq!(
            run(&request(
                "split_pipe",
                &[("mu_pp_s", 0.3 * (1.0 + 1e-12)), ("mu_pp_r", 0.9)],
                MaterialState::Dry
            ))
            .unwrap(),
            20.5
        );
        assert!(
            run(&request(
                "split_pipe",
                &[("mu_pp_s", 0.3 * (1.0 + 1e-6)), ("mu_pp_r", 0.9)],
                MaterialState::Dry
            ))
            .is_err()
        );
        assert_eq!(
            run(&request(
                "split_pipe",
                &[("ed_c", 1e5)],
                MaterialState::Moist
            ))
            .unwrap(),
            24.0
        );
        assert_eq!(
            run(&request("split_pipe", &[], MaterialState::Moist)).unwrap(),
            25.0
        );
        assert_eq!(
            run(&request("split_pipe", &[], MaterialState::Dry)).unwrap(),
            21.0
        );
        let err = run(&request(
            "full_pipe",
            &[("mu_pp_s", 0.3)],
            MaterialState::Dry,
        ))
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("full_pipe") && err.contains("mu_pp_s=0.3"),
            "{err}"
        );
    }

    #[test]
    fn noise_columns_scatter_by_seed_and_stay_deterministic() {
        let csv = "rig,ed_c,repose_angle,noise.repose_angle\nsplit_pipe,40000,30,2\n";
        let e = ImportEngine::from_bytes(csv.as_bytes(), Path::new("r.csv"), schemas()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let mut values = Vec::new();
        for seed in 0..2000u64 {
            let mut req = request("split_pipe", &[("ed_c", 40000.0)], MaterialState::Moist);
            req.seed = seed;
            let a = e
                .run(&req, None, dir.path(), &NoProgress)
                .unwrap()
                .responses["repose_angle"];
            let b = e
                .run(&req, None, dir.path(), &NoProgress)
                .unwrap()
                .responses["repose_angle"];
            assert_eq!(a, b, "same request, same answer");
            values.push(a);
        }
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let sd = (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        // Mean: sd of the sample mean 2/√2000 = 0.045, so 0.2 is 4.5 sd;
        // sample sd: relative sd √(1/(2·2000)) = 1.6 %, so 10 % is 6 sd.
        assert!((mean - 30.0).abs() < 0.2, "mean {mean}");
        assert!((sd - 2.0).abs() < 0.2, "sd {sd}");
        let bad = "rig,ed_c,repose_angle,noise.repose_angle\nsplit_pipe,40000,,2\n";
        assert!(ImportEngine::from_bytes(bad.as_bytes(), Path::new("r.csv"), schemas()).is_err());
    }

    #[test]
    fn settings_columns_tell_runs_apart() {
        let csv =
            "rig,settings.container,bulk_density\nbulk_density,,1800\nbulk_density,large,1900\n";
        let e = ImportEngine::from_bytes(csv.as_bytes(), Path::new("r.csv"), schemas()).unwrap();
        let mut req = request("bulk_density", &[], MaterialState::Dry);
        req.settings = serde_json::json!({"preset": "full"});
        assert_eq!(
            e.run(&req, None, Path::new("."), &NoProgress)
                .unwrap()
                .responses["bulk_density"],
            1800.0
        );
        req.settings = serde_json::json!({"preset": "full", "container": "large"});
        assert_eq!(
            e.run(&req, None, Path::new("."), &NoProgress)
                .unwrap()
                .responses["bulk_density"],
            1900.0
        );
    }

    #[test]
    fn ambiguous_and_malformed_rows_are_errors() {
        let csv = "rig,ed_c,repose_angle\nsplit_pipe,1,2\nsplit_pipe,1,3\n";
        let e = ImportEngine::from_bytes(csv.as_bytes(), Path::new("r.csv"), schemas()).unwrap();
        let err = e
            .run(
                &request("split_pipe", &[("ed_c", 1.0)], MaterialState::Moist),
                None,
                Path::new("."),
                &NoProgress,
            )
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("2 matching rows") && err.contains("lines 2, 3"),
            "{err}"
        );
        let err =
            ImportEngine::from_bytes(b"rig,ed_c\nsplit_pipe,abc\n", Path::new("r.csv"), schemas())
                .unwrap_err()
                .to_string();
        assert!(err.contains("r.csv:2") && err.contains("`abc`"), "{err}");
        let err = ImportEngine::from_bytes(b"rig,bogus\n", Path::new("r.csv"), schemas())
            .unwrap_err()
            .to_string();
        assert!(err.contains("unknown column `bogus`"), "{err}");
    }
}
