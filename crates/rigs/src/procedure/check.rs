//! The checks a procedure passes when its rig file loads: names, references
//! and the field path of every expression ([`Procedure::check`]).

use super::*;

impl Procedure {
    /// Checks names and references once, when the file loads: every name an
    /// expression reads is a setting, a particle quantity or a derived
    /// quantity; walls are added before they are moved or removed and
    /// never twice; every measurement is sampled at most once and exists.
    pub fn check(&self, settings: &[&str]) -> Result<(), Problem> {
        let mut known: Vec<String> = settings.iter().map(|s| s.to_string()).collect();
        known.extend(PARTICLE_NAMES.iter().map(|(n, _)| n.to_string()));
        for name in self.derived.keys() {
            if known.contains(name) || name == "pi" {
                return Err(problem(
                    format!("procedure.derived.{name}"),
                    "this name is already a setting or a particle quantity; choose another",
                ));
            }
        }
        known.extend(self.derived.keys().cloned());
        let mut exprs: Vec<(String, &Expr)> = Vec::new();
        for (k, e) in &self.derived {
            exprs.push((format!("procedure.derived.{k}"), e));
        }
        self.visit_exprs(&mut |field, e| exprs.push((field, e)));
        for (field, e) in exprs {
            if let Some(n) = e.names().into_iter().find(|n| !known.contains(n)) {
                return Err(problem(
                    field,
                    format!(
                        "`{e}` reads `{n}`, which is neither a setting, a particle quantity ({}) nor a derived quantity",
                        PARTICLE_NAMES
                            .iter()
                            .map(|(n, _)| *n)
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
        }
        let mut walls: Vec<&str> = Vec::new();
        for (i, w) in self.walls.iter().enumerate() {
            add_wall_name(&mut walls, w, &format!("procedure.walls[{i}]"))?;
        }
        let mut sampled: Vec<&str> = Vec::new();
        for (i, step) in self.steps.iter().enumerate() {
            let at = format!("procedure.steps[{i}]");
            match step {
                Step::AddWall(w) => add_wall_name(&mut walls, w, &format!("{at}.add_wall"))?,
                Step::RemoveWall(name) => {
                    let k = walls.iter().position(|w| w == name).ok_or_else(|| {
                        problem(
                            format!("{at}.remove_wall"),
                            format!(
                                "no wall `{name}` is present here; present: {}",
                                walls.join(", ")
                            ),
                        )
                    })?;
                    walls.remove(k);
                }
                Step::Motion { wall, .. } => {
                    if !walls.contains(&wall.as_str()) {
                        return Err(problem(
                            format!("{at}.motion.wall"),
                            format!(
                                "no wall `{wall}` is present here; present: {}",
                                walls.join(", ")
                            ),
                        ));
                    }
                }
                Step::Run(r) => {
                    if r.phase.is_empty()
                        || !r
                            .phase
                            .chars()
                            .all(|c| c.is_ascii_alphanumeric() || c == '_')
                    {
                        return Err(problem(
                            format!("{at}.run.phase"),
                            format!("`{}`: a phase name is letters, digits and _", r.phase),
                        ));
                    }
                    for m in &r.sample {
                        if !self.measure.contains_key(m) {
                            return Err(problem(
                                format!("{at}.run.sample"),
                                format!(
                                    "`{m}` is not a measurement of this rig (procedure.measure)"
                                ),
                            ));
                        }
                        if sampled.contains(&m.as_str()) {
                            return Err(problem(
                                format!("{at}.run.sample"),
                                format!("`{m}` is already sampled in an earlier step"),
                            ));
                        }
                        sampled.push(m);
                    }
                    if !r.sample.is_empty() && r.settle.is_some() {
                        return Err(problem(
                            format!("{at}.run"),
                            "a step samples or settles, not both: sample in a step of fixed time (after a settling step)",
                        ));
                    }
                    if r.sample.is_empty() != r.sample_every.is_none() {
                        return Err(problem(
                            format!("{at}.run"),
                            "`sample` and `sample_every` go together: list the measurements and the time between samples",
                        ));
                    }
                }
                Step::Insert(_) | Step::DeleteBelow(_) => {}
            }
        }
        let mut all_walls: Vec<&str> = self.walls.iter().map(|w| w.name.as_str()).collect();
        for step in &self.steps {
            if let Step::AddWall(w) = step {
                all_walls.push(&w.name);
            }
        }
        for (name, t) in &self.series {
            let at = format!("procedure.series.{name}");
            if name.is_empty()
                || !name
                    .chars()
                    .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
                || RESERVED_SERIES.contains(&name.as_str())
                || name.starts_with("wall_")
            {
                return Err(problem(
                    at,
                    format!(
                        "`{name}`: a series column is lower-case letters, digits and _, and not one every record has ({}, wall_*)",
                        RESERVED_SERIES.join(", ")
                    ),
                ));
            }
            if let Tracked::WallPosition { wall, .. } = t
                && !all_walls.contains(&wall.as_str())
            {
                return Err(problem(
                    format!("{at}.wall_position.wall"),
                    format!(
                        "no wall `{wall}` in this procedure; walls: {}",
                        all_walls.join(", ")
                    ),
                ));
            }
        }
        if self.measure.is_empty() {
            return Err(problem(
                "procedure.measure",
                "a procedure measures at least one response",
            ));
        }
        Ok(())
    }

    /// Calls `f` with every expression outside `derived` and its field path.
    fn visit_exprs<'a>(&'a self, f: &mut dyn FnMut(String, &'a Expr)) {
        let v3 = |f: &mut dyn FnMut(String, &'a Expr), at: &str, v: &'a Vec3Expr| {
            for (i, e) in v.iter().enumerate() {
                f(format!("{at}[{i}]"), e);
            }
        };
        v3(f, "procedure.domain.min", &self.domain.min);
        v3(f, "procedure.domain.max", &self.domain.max);
        if let Some(e) = &self.remove_below {
            f("procedure.remove_below".into(), e);
        }
        let wall = |f: &mut dyn FnMut(String, &'a Expr), at: &str, w: &'a WallDef| {
            for (i, s) in w.mesh.iter().enumerate() {
                let at = format!("{at}.mesh[{i}]");
                match s {
                    Shape::Cylinder {
                        base,
                        radius,
                        height,
                        segments,
                        rings,
                        ..
                    } => {
                        v3(f, &format!("{at}.cylinder.base"), base);
                        f(format!("{at}.cylinder.radius"), radius);
                        f(format!("{at}.cylinder.height"), height);
                        f(format!("{at}.cylinder.segments"), segments);
                        if let Some(r) = rings {
                            f(format!("{at}.cylinder.rings"), r);
                        }
                    }
                    Shape::Disc {
                        center,
                        radius,
                        segments,
                    } => {
                        v3(f, &format!("{at}.disc.center"), center);
                        f(format!("{at}.disc.radius"), radius);
                        f(format!("{at}.disc.segments"), segments);
                    }
                    Shape::Rectangle {
                        corner,
                        u,
                        v,
                        nu,
                        nv,
                    } => {
                        v3(f, &format!("{at}.rectangle.corner"), corner);
                        v3(f, &format!("{at}.rectangle.u"), u);
                        v3(f, &format!("{at}.rectangle.v"), v);
                        for (k, n) in [("nu", nu), ("nv", nv)] {
                            if let Some(n) = n {
                                f(format!("{at}.rectangle.{k}"), n);
                            }
                        }
                    }
                    Shape::BoxOpenTop { min, max } => {
                        v3(f, &format!("{at}.box_open_top.min"), min);
                        v3(f, &format!("{at}.box_open_top.max"), max);
                    }
                }
            }
            if let Some(r) = &w.rotate {
                v3(f, &format!("{at}.rotate.origin"), &r.origin);
                v3(f, &format!("{at}.rotate.axis"), &r.axis);
                f(format!("{at}.rotate.angle_deg"), &r.angle_deg);
            }
            if let Some(m) = &w.motion {
                motion_exprs(f, &format!("{at}.motion"), m);
            }
        };
        for (i, w) in self.walls.iter().enumerate() {
            wall(f, &format!("procedure.walls[{i}]"), w);
        }
        for (i, step) in self.steps.iter().enumerate() {
            let at = format!("procedure.steps[{i}]");
            match step {
                Step::Insert(s) => {
                    match &s.region {
                        RegionDef::Box { min, max } => {
                            v3(f, &format!("{at}.insert.region.box.min"), min);
                            v3(f, &format!("{at}.insert.region.box.max"), max);
                        }
                        RegionDef::Cylinder {
                            center,
                            radius,
                            z_min,
                            z_max,
                        } => {
                            let at = format!("{at}.insert.region.cylinder");
                            v3(f, &format!("{at}.center"), center);
                            f(format!("{at}.radius"), radius);
                            f(format!("{at}.z_min"), z_min);
                            f(format!("{at}.z_max"), z_max);
                        }
                    }
                    f(format!("{at}.insert.count"), &s.count);
                    f(format!("{at}.insert.rate"), &s.rate);
                    if let Some(v) = &s.velocity {
                        v3(f, &format!("{at}.insert.velocity"), v);
                    }
                }
                Step::Run(r) => {
                    f(format!("{at}.run.time"), &r.time);
                    if let Some(s) = &r.settle {
                        f(format!("{at}.run.settle.ke_per_clump"), &s.ke_per_clump);
                        f(format!("{at}.run.settle.min_time"), &s.min_time);
                    }
                    if let Some(e) = &r.sample_every {
                        f(format!("{at}.run.sample_every"), e);
                    }
                }
                Step::Motion { motion, .. } => {
                    motion_exprs(f, &format!("{at}.motion.motion"), motion)
                }
                Step::AddWall(w) => wall(f, &format!("{at}.add_wall"), w),
                Step::RemoveWall(_) => {}
                Step::DeleteBelow(e) => f(format!("{at}.delete_below"), e),
            }
        }
        for (name, t) in &self.series {
            let at = format!("procedure.series.{name}");
            match t {
                Tracked::MassInCylinder {
                    centre,
                    radius,
                    z_min,
                    z_max,
                } => {
                    let at = format!("{at}.mass_in_cylinder");
                    f(format!("{at}.centre[0]"), &centre[0]);
                    f(format!("{at}.centre[1]"), &centre[1]);
                    f(format!("{at}.radius"), radius);
                    f(format!("{at}.z_min"), z_min);
                    f(format!("{at}.z_max"), z_max);
                }
                Tracked::TopOfParticles => {}
                Tracked::WallPosition { start, .. } => {
                    f(format!("{at}.wall_position.start"), start)
                }
            }
        }
        for (name, m) in &self.measure {
            let at = format!("procedure.measure.{name}.method");
            match &m.method {
                Measurement::BulkDensity {
                    centre,
                    radius,
                    z_min,
                    z_max,
                } => {
                    let at = format!("{at}.bulk_density");
                    f(format!("{at}.centre[0]"), &centre[0]);
                    f(format!("{at}.centre[1]"), &centre[1]);
                    f(format!("{at}.radius"), radius);
                    f(format!("{at}.z_min"), z_min);
                    f(format!("{at}.z_max"), z_max);
                }
                Measurement::FlankAngle(fa) => {
                    let FlankAngleDef {
                        x_range,
                        z_range,
                        y_range,
                        base_z,
                        flank,
                        lo_frac,
                        hi_frac,
                        min_height_particles,
                        ..
                    } = &**fa;
                    let at = format!("{at}.flank_angle");
                    for (k, pair) in [
                        ("x_range", Some(x_range)),
                        ("z_range", Some(z_range)),
                        ("y_range", y_range.as_ref()),
                        ("flank", Some(flank)),
                    ] {
                        if let Some(p) = pair {
                            f(format!("{at}.{k}[0]"), &p[0]);
                            f(format!("{at}.{k}[1]"), &p[1]);
                        }
                    }
                    f(format!("{at}.base_z"), base_z);
                    for (k, e) in [
                        ("lo_frac", lo_frac),
                        ("hi_frac", hi_frac),
                        ("min_height_particles", min_height_particles),
                    ] {
                        if let Some(e) = e {
                            f(format!("{at}.{k}"), e);
                        }
                    }
                }
            }
        }
    }
}

fn motion_exprs<'a>(f: &mut dyn FnMut(String, &'a Expr), at: &str, m: &'a Motion) {
    match m {
        Motion::Fixed => {}
        Motion::Linear { velocity } => {
            for (i, e) in velocity.iter().enumerate() {
                f(format!("{at}.linear.velocity[{i}]"), e);
            }
        }
        Motion::Rotate { origin, axis, rpm } => {
            for (i, e) in origin.iter().enumerate() {
                f(format!("{at}.rotate.origin[{i}]"), e);
            }
            for (i, e) in axis.iter().enumerate() {
                f(format!("{at}.rotate.axis[{i}]"), e);
            }
            f(format!("{at}.rotate.rpm"), rpm);
        }
    }
}

fn add_wall_name<'a>(walls: &mut Vec<&'a str>, w: &'a WallDef, at: &str) -> Result<(), Problem> {
    if w.name.is_empty()
        || !w
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_')
    {
        return Err(problem(
            format!("{at}.name"),
            format!("`{}`: a wall name is letters, digits and _", w.name),
        ));
    }
    if walls.contains(&w.name.as_str()) {
        return Err(problem(
            format!("{at}.name"),
            format!("a wall `{}` is already present", w.name),
        ));
    }
    if w.mesh.is_empty() {
        return Err(problem(
            format!("{at}.mesh"),
            "a wall needs at least one shape",
        ));
    }
    walls.push(&w.name);
    Ok(())
}
