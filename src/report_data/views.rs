//! Side views of the final particle snapshots (`particles_final.vtk`) with their fitted repose lines.

use demflow_dem::output_read::read_vtk_spheres;
use demflow_report::{Circle, Quantity, SideView, ViewLine};
use serde_json::Value;

use super::num;

use super::Collector;

impl<'a> Collector<'a> {
    pub(super) fn side_views(&mut self) -> Vec<SideView> {
        let mut views = Vec::new();
        for rig in ["full_pipe", "split_pipe", "double_cell", "silo", "chute"] {
            // Runs at the calibrated values first (verification, then
            // validation), else the first stage run that wrote a snapshot.
            let mut sims = self.sims_of_rig(rig);
            let rank = |s: &Option<String>| match s.as_deref() {
                Some("verification") => 0,
                Some("validation") => 1,
                Some("sensitivity") => 3,
                _ => 2,
            };
            sims.sort_by_key(|(_, s)| rank(s));
            let Some((id, stage)) = sims.into_iter().find(|(id, _)| {
                self.value(id).is_some_and(|v| {
                    v.get("files")
                        .and_then(Value::as_array)
                        .is_some_and(|f| f.iter().any(|f| f == "particles_final.vtk"))
                })
            }) else {
                continue;
            };
            let out = self.output(&id).expect("found above");
            let path = out.file("particles_final.vtk");
            let (pos, radii) = match read_vtk_spheres(&path) {
                Ok(p) => p,
                Err(e) => {
                    self.warnings.push(format!("side view {id}: {e}"));
                    continue;
                }
            };
            let circles = demflow_measure::side_view(&pos, &radii, demflow_measure::ViewAxis::Y)
                .into_iter()
                .map(|(x, z, r)| Circle {
                    x: x * 1e3,
                    z: z * 1e3,
                    r: r * 1e3,
                    value: z * 1e3,
                })
                .collect();
            let when = match stage.as_deref() {
                Some("verification") | Some("validation") => "calibrated values".to_string(),
                Some(s) => format!("stage {s}"),
                None => String::new(),
            };
            views.push(SideView {
                id: id.replace('/', "-"),
                title: format!("{} ({id}, {when})", rig.replace('_', " ")),
                length_unit: "mm".into(),
                colour_by: Quantity {
                    name: "height".into(),
                    unit: "mm".into(),
                },
                circles,
                lines: repose_lines(&out.value["details"]),
                walls: Vec::new(),
                node: self.key(&id),
            });
        }
        views
    }
}

/// Fitted repose lines of a rig's measurement details, in mm on the x–z
/// side view: for a heap (full and split pipe) the sectors facing −x and +x,
/// for the double cell every planar flank found.
pub fn repose_lines(details: &Value) -> Vec<ViewLine> {
    let mut lines = Vec::new();
    if let Some(heap) = details.get("heap") {
        let cx = num(heap, "/centre/0").unwrap_or(0.0);
        let sectors: Vec<&Value> = heap
            .get("sectors")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
            .filter(|s| s.get("fit").is_some_and(|f| !f.is_null()))
            .collect();
        // Per side of the view (+x is 0°, −x is 180° around the heap axis),
        // the fitted sector whose middle lies nearest that direction, if
        // within 90° of it (first wins a tie).
        for (side, dir) in [(1.0, 0.0), (-1.0, 180.0)] {
            let dist = |s: &Value| {
                let mid = 0.5
                    * (num(s, "/from_deg").unwrap_or(f64::NAN)
                        + num(s, "/to_deg").unwrap_or(f64::NAN));
                let d = (mid - dir).rem_euclid(360.0);
                d.min(360.0 - d)
            };
            let Some(s) = sectors
                .iter()
                .filter(|s| dist(s) < 90.0)
                .min_by(|a, b| dist(a).total_cmp(&dist(b)))
            else {
                continue;
            };
            let f = &s["fit"];
            let (Some(slope), Some(b), Some(r0), Some(r1)) = (
                num(f, "/slope"),
                num(f, "/intercept"),
                num(f, "/radius_window/0"),
                num(f, "/radius_window/1"),
            ) else {
                continue;
            };
            let z = |r: f64| (b + slope * r) * 1e3;
            lines.push(ViewLine {
                label: format!(
                    "{} flank {}°",
                    if side > 0.0 { "right" } else { "left" },
                    num(s, "/angle_deg")
                        .map(|a| format!("{a:.1}"))
                        .unwrap_or_else(|| "?".into())
                ),
                from: [(cx + side * r0) * 1e3, z(r0)],
                to: [(cx + side * r1) * 1e3, z(r1)],
            });
        }
    }
    if let Some(angles) = details.get("angles") {
        for k in [
            "drained_left",
            "drained_right",
            "poured_left",
            "poured_right",
        ] {
            let Some(a) = angles.get(k).filter(|a| !a.is_null()) else {
                continue;
            };
            let (Some(slope), Some(toe), Some(base), Some(x0), Some(x1)) = (
                num(a, "/slope"),
                num(a, "/toe_x"),
                num(a, "/base_z"),
                num(a, "/x_window/0"),
                num(a, "/x_window/1"),
            ) else {
                continue;
            };
            let z = |x: f64| (base + slope * (x - toe)) * 1e3;
            lines.push(ViewLine {
                label: format!(
                    "{} {}°",
                    k.replace('_', " "),
                    num(a, "/angle_deg")
                        .map(|a| format!("{a:.1}"))
                        .unwrap_or_else(|| "?".into())
                ),
                from: [x0 * 1e3, z(x0)],
                to: [x1 * 1e3, z(x1)],
            });
        }
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn heap_sectors_facing_the_view_become_flank_lines() {
        // Heap centred at x = 10 mm; 4 sectors; the 0°–90° sector faces +x,
        // 180°–270° faces −x. Flank z = 0.05 − 1.0·r (45°) on r ∈ [0.01, 0.04].
        let fit = json!({"slope": -1.0, "intercept": 0.05, "radius_window": [0.01, 0.04]});
        let d = json!({"heap": {"centre": [0.01, 0.0], "sectors": [
            {"from_deg": 0.0, "to_deg": 90.0, "angle_deg": 45.0, "fit": fit},
            {"from_deg": 90.0, "to_deg": 180.0, "angle_deg": 44.0, "fit": fit},
            {"from_deg": 180.0, "to_deg": 270.0, "angle_deg": 46.0, "fit": fit},
            {"from_deg": 270.0, "to_deg": 360.0, "angle_deg": 47.0, "fit": null}
        ]}});
        let l = repose_lines(&d);
        assert_eq!(l.len(), 2, "{l:?}");
        let right = &l[0];
        assert!(right.label.starts_with("right") && right.label.contains("45.0°"));
        assert!((right.from[0] - 20.0).abs() < 1e-9 && (right.from[1] - 40.0).abs() < 1e-9);
        assert!((right.to[0] - 50.0).abs() < 1e-9 && (right.to[1] - 10.0).abs() < 1e-9);
        let left = &l[1];
        assert!(
            left.label.starts_with("left") && left.label.contains("44"),
            "{left:?}"
        );
        assert!((left.from[0] - 0.0).abs() < 1e-9 && (left.to[0] + 30.0).abs() < 1e-9);
        // Double-cell flank through its toe (x 0.1 m, base 0.02 m).
        let d = json!({"angles": {"poured_right": {"slope": -0.5, "toe_x": 0.1, "base_z": 0.02,
            "x_window": [0.06, 0.08], "angle_deg": 26.6}}});
        let l = repose_lines(&d);
        assert_eq!(l.len(), 1);
        assert!(
            (l[0].from[1] - 40.0).abs() < 1e-9 && (l[0].to[1] - 30.0).abs() < 1e-9,
            "{l:?}"
        );
    }
}
