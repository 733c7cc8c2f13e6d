//! The warnings a campaign's simulations raised, summarised per stage.
//!
//! A rig run warns when its result is usable but suspect: a heap fewer
//! than ten particle sizes tall, a settling phase that hit its time limit,
//! a wall-shear sample that did not slide on the liner. Those warnings live
//! in each simulation's `details.warnings` (and `details.heap_warnings`);
//! `params` and the report show them grouped, so that a user sees that
//! 9 of 18 friction runs had too low a heap without opening 18 files.

use std::collections::BTreeMap;

use serde::Serialize;
use serde_json::Value;

/// One kind of warning in one stage.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WarningGroup {
    /// The stage (or section: verification, validation, sensitivity).
    pub stage: String,
    /// Simulations in the stage that raised it.
    pub simulations: usize,
    /// Simulations of the stage with an output.
    pub of: usize,
    /// The first simulation that raised it, and its message.
    pub example_node: String,
    /// That message.
    pub example: String,
}

/// A warning's kind: its text with numbers blanked, up to the first colon
/// or parenthesis (the rest is the specific values).
fn kind(w: &str) -> String {
    let head = w.split([':', '(']).next().unwrap_or(w);
    head.chars()
        .map(|c| {
            if c.is_ascii_digit() || c == '.' {
                '#'
            } else {
                c
            }
        })
        .collect::<String>()
        .trim()
        .to_string()
}

/// The messages of one simulation output's `details`.
pub fn messages(output: &Value) -> Vec<String> {
    let d = &output["details"];
    ["warnings", "heap_warnings"]
        .iter()
        .filter_map(|k| d.get(*k).and_then(Value::as_array))
        .flatten()
        .filter_map(|w| match w {
            Value::String(s) => Some(s.clone()),
            Value::Null => None,
            other => Some(other.to_string()),
        })
        .collect()
}

/// Group `(stage, node id, output)` of simulations by stage and warning
/// kind, in the order first seen.
pub fn summarise<'a>(
    sims: impl IntoIterator<Item = (&'a str, &'a str, &'a Value)>,
) -> Vec<WarningGroup> {
    let mut of: BTreeMap<String, usize> = BTreeMap::new();
    let mut groups: Vec<(String, String, WarningGroup)> = Vec::new();
    for (stage, node, out) in sims {
        *of.entry(stage.to_string()).or_default() += 1;
        let mut seen = Vec::new();
        for m in messages(out) {
            let k = kind(&m);
            if seen.contains(&k) {
                continue;
            }
            seen.push(k.clone());
            match groups.iter_mut().find(|(s, kk, _)| s == stage && *kk == k) {
                Some((_, _, g)) => g.simulations += 1,
                None => groups.push((
                    stage.to_string(),
                    k,
                    WarningGroup {
                        stage: stage.to_string(),
                        simulations: 1,
                        of: 0,
                        example_node: node.to_string(),
                        example: m,
                    },
                )),
            }
        }
    }
    groups
        .into_iter()
        .map(|(s, _, mut g)| {
            g.of = of[&s];
            g
        })
        .collect()
}

impl WarningGroup {
    /// One line: `friction: 9 of 18 simulations: <example> (e.g. NODE)`.
    pub fn line(&self) -> String {
        format!(
            "{}: {} of {} simulations: {} (e.g. {})",
            self.stage, self.simulations, self.of, self.example, self.example_node
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn warnings_group_by_kind_per_stage_whatever_their_numbers() {
        let a = json!({"details": {"warnings": ["phase `settle` did not settle: it hit 0.8 s"],
            "heap_warnings": ["the heap is only 4.7 particle sizes tall (37.8 mm)"]}});
        let b = json!({"details": {"heap_warnings": ["the heap is only 5.3 particle sizes tall (42.1 mm)"]}});
        let c = json!({"details": {"warnings": []}});
        let g = summarise([
            ("friction", "sim/friction/full_pipe/p1", &a),
            ("friction", "sim/friction/full_pipe/p2", &b),
            ("friction", "sim/friction/split_pipe/p1", &c),
            ("density", "sim/density/bulk_density/p1", &a),
        ]);
        assert_eq!(g.len(), 4, "{g:?}");
        let heap = g
            .iter()
            .find(|x| x.stage == "friction" && x.example.contains("heap"))
            .unwrap();
        assert_eq!((heap.simulations, heap.of), (2, 3));
        assert_eq!(heap.example_node, "sim/friction/full_pipe/p1");
        assert!(
            heap.line()
                .starts_with("friction: 2 of 3 simulations: the heap is only 4.7")
        );
        let d = g.iter().filter(|x| x.stage == "density").count();
        assert_eq!(d, 2);
        assert!(g.iter().all(|x| x.stage != "friction" || x.of == 3));
    }
}
