# The dissertation campaign (iron-ore.yaml) with multi-fidelity stages
# (issue 14, docs/fidelity.md "Multi-fidelity stages"): a stage's design
# runs at its rig's cheap `quick` preset, then a few runs at the `full`
# preset, each placed at the current best estimate of the full-fidelity
# solution, correct the cheap curve (y_full = rho * y_quick + delta) and the
# stage solves the corrected curve. Same particle model (box 4) as
# iron-ore.yaml: a preset changes procedure and geometry, never the
# particle, so the corrected values hold for the dissertation's clump.
# `demflow plan` prints both fidelities' runs and costs per stage and the
# total, to compare with `demflow plan pipelines/iron-ore.yaml`.
#
# Which stages: those whose quick preset is cheaper at this particle model
# (`demflow plan` estimates, embedded engine, CPU-h of the design at full /
# at quick): wall_friction 10.8 / 0.27, friction 69.9 / 5.2, cohesion
# 4.8 / 0.92. The density stage stays at full fidelity (its quick cup,
# deepened for x2 clumps, costs more than the full cup with these clumps),
# adhesion too (seconds either way). Never run: whether each quick design
# brackets its lab target is not yet known (the quick presets were tuned for
# x2 clumps); one that does not places its first correction point where it
# comes closest, and says so.
#
# The iron-ore campaign of the dissertation (Guya 2018): iron ore
# (+2 mm −4.75 mm) on perspex, calibrated in five stages (framework.md,
# Table 5.1) with the dissertation's exact design points, then verified,
# probed one parameter at a time and validated in a silo and a chute.
# Schema: docs/campaign.md. Paths are relative to this file.
campaign: iron-ore-multifidelity
engine: embedded
seed: 10007

# Box 4: one clump of two touching spheres (r 1.5 mm at the origin,
# r 0.5 mm at 2 mm on x). Calibrated values hold only for this model.
particle:
  spheres:
    - {center: [0.0, 0.0, 0.0], radius: 1.5e-3}
    - {center: [2.0e-3, 0.0, 0.0], radius: 0.5e-3}

# Boxes 1 and 3: lab tests (one node each).
lab:
  drop_pp:       {kind: drop_test, file: lab/iron-ore/drop_test_particle_particle.csv}
  drop_pw:       {kind: drop_test, file: lab/iron-ore/drop_test_particle_wall.csv}
  incline_dry:   {kind: inclined_plane, file: lab/iron-ore/inclined_plane_dry.csv}
  incline_moist: {kind: inclined_plane_moist, file: lab/iron-ore/inclined_plane_moist.csv}
  bulk_small:    {kind: bulk_density, file: lab/iron-ore/bulk_density_small_container.csv}
  bulk_large:    {kind: bulk_density, file: lab/iron-ore/bulk_density_large_container.csv}
  wall_shear:    {kind: wall_shear_steps, file: lab/iron-ore/jenike_wall_shear_steps.csv}
  full_pipe:     {kind: repose_angle, file: lab/iron-ore/angles_of_repose.csv, test: full_pipe, condition: pipe_diameter_94mm, material: dry}
  split_dry:     {kind: repose_angle, file: lab/iron-ore/angles_of_repose.csv, test: split_pipe, condition: pipe_diameter_94mm, material: dry}
  split_moist:   {kind: repose_angle, file: lab/iron-ore/angles_of_repose.csv, test: split_pipe, condition: pipe_diameter_94mm, material: moist_1.2pct}
  dc_drained:    {kind: repose_angle, file: lab/iron-ore/angles_of_repose.csv, test: double_cell_drained, condition: upper_depth_50mm}
  dc_poured:     {kind: repose_angle, file: lab/iron-ore/angles_of_repose.csv, test: double_cell_poured, condition: upper_depth_50mm}
  silo_dry:      {kind: silo_discharge, file: lab/iron-ore/silo_discharge.csv, material: dry, loadcell_summary: lab/iron-ore/silo_discharge_loadcell_summary.csv}
  silo_moist:    {kind: silo_discharge, file: lab/iron-ore/silo_discharge.csv, material: moist_1.2pct, loadcell_summary: lab/iron-ore/silo_discharge_loadcell_summary.csv}
  chute_dry:     {kind: chute_remaining_mass, file: lab/iron-ore/chute_remaining_mass.csv, material: dry}
  chute_moist:   {kind: chute_remaining_mass, file: lab/iron-ore/chute_remaining_mass.csv, material: moist_1.2pct}
  psd:           {kind: particle_size_distribution, file: lab/iron-ore/particle_size_distribution.csv}

# Every DEM parameter and where its value comes from (boxes 1, 2, 5).
parameters:
  E_particle:  {literature: 1.0e7, note: "deliberately soft; results insensitive, larger time step"}
  E_wall:      {literature: 1.0e7}
  nu_particle: {literature: 0.24}
  nu_wall:     {literature: 0.37}
  e_pp:        {lab: drop_pp.e}
  e_pw:        {lab: drop_pw.e}
  mu_pw_r:     {lab: incline_dry.mu_r}
  mu_pw_s:     {stage: wall_friction}
  mu_pp_s:     {stage: friction, provisional: 0.5}
  mu_pp_r:     {stage: friction, provisional: 0.5}
  rho_p:       {stage: density, provisional: 3609}
  ed_a:        {stage: adhesion, provisional: 0}
  ed_c:        {stage: cohesion, provisional: 0}

# Rig settings, passed to the engine as they are (full fidelity).
rigs:
  bulk_density:   {preset: full}
  wall_shear:     {preset: full}
  full_pipe:      {preset: full}
  split_pipe:     {preset: full}
  double_cell:    {preset: full}
  inclined_plane: {preset: full}
  silo:           {preset: full}
  chute:          {preset: full}

# Box 5, in the order of Table 5.1.
stages:
  - name: wall_friction
    calibrates: [mu_pw_s]
    material: dry
    design: {levels: [0.2, 0.4, 0.6, 0.9]}
    responses:
      - {rig: wall_shear, response: wall_friction_angle, target: {lab: wall_shear.wall_friction_angle}}
    fit: {order: 2}
    fidelity: {design: quick, correct: full, points: 2}

  - name: friction
    calibrates: [mu_pp_s, mu_pp_r]
    material: dry
    # The dissertation's CCD as printed (ccd: {lower: [0.3, 0.3], upper:
    # [0.9, 0.9], round: 2} would give 1.02 where it printed 1.00).
    design:
      points: [[0.18, 0.60], [0.30, 0.30], [0.30, 0.90], [0.60, 0.18], [0.60, 0.60],
               [0.60, 1.00], [0.90, 0.30], [0.90, 0.90], [1.00, 0.60]]
    responses:
      - {rig: full_pipe, response: repose_angle, target: {lab: full_pipe.repose_angle}}
      - {rig: split_pipe, response: repose_angle, target: {lab: split_dry.repose_angle}}
    fit: {surface: 2}
    fidelity: {design: quick, correct: full, points: 2}

  - name: density
    calibrates: [rho_p]
    material: dry
    design: {levels: [2000, 3000, 4000, 5000]}
    responses:
      - {rig: bulk_density, response: bulk_density, target: {lab: bulk_small.bulk_density}}
    fit: {order: 1}

  - name: adhesion
    calibrates: [ed_a]
    material: moist
    design: {levels: [0, 5000, 10000, 15000, 20000, 25000, 30000]}
    responses:
      - {rig: inclined_plane, response: sliding_angle, target: {lab: incline_moist.sliding_angle}}
    fit: {order: 1}

  - name: cohesion
    calibrates: [ed_c]
    material: moist
    design: {levels: [75000, 100000, 125000, 150000, 175000, 200000, 225000]}
    responses:
      - {rig: split_pipe, response: repose_angle, target: {lab: split_moist.repose_angle}}
    fit: {order: 1}
    fidelity: {design: quick, correct: full, points: 2}

# Each calibration rig rerun at the calibrated values.
verification:
  - {name: bulk_small, rig: bulk_density, response: bulk_density, target: {lab: bulk_small.bulk_density}}
  - {name: bulk_large, rig: bulk_density, response: bulk_density, settings: {container: large}, target: {lab: bulk_large.bulk_density}}
  - {name: wall_friction, rig: wall_shear, response: wall_friction_angle, target: {lab: wall_shear.wall_friction_angle}}
  - {name: full_pipe, rig: full_pipe, response: repose_angle, target: {lab: full_pipe.repose_angle}}
  - {name: split_pipe, rig: split_pipe, response: repose_angle, target: {lab: split_dry.repose_angle}}
  - {name: double_cell_drained, rig: double_cell, response: drained_angle, target: {lab: dc_drained.repose_angle}}
  - {name: double_cell_poured, rig: double_cell, response: poured_angle, target: {lab: dc_poured.repose_angle}}
  - {name: split_pipe_moist, rig: split_pipe, response: repose_angle, material: moist, target: {lab: split_moist.repose_angle}}

# One parameter at a time; % deviation from the run at calibrated values.
sensitivity:
  - name: bulk_density
    rig: bulk_density
    response: bulk_density
    vary: {mu_pp_s: [0.1, 1.0], mu_pp_r: [0.1, 1.0], mu_pw_s: [0.1, 1.0], mu_pw_r: [0.1, 1.0], e_pp: [0.1, 1.0], e_pw: [0.1, 1.0]}
  - name: wall_friction
    rig: wall_shear
    response: wall_friction_angle
    vary: {mu_pw_r: [0.2, 0.4, 0.6, 0.9]}
  - name: full_pipe
    rig: full_pipe
    response: repose_angle
    vary: {e_pp: [0.1, 1.0], mu_pw_s: [0.1], rho_p: [2000, 5000]}
  - name: split_pipe
    rig: split_pipe
    response: repose_angle
    vary: {e_pp: [0.1, 1.0], mu_pw_s: [0.1], rho_p: [2000, 5000]}
  - name: silo
    rig: silo
    response: mass_flow_rate
    vary: {mu_pp_s: [0.1], mu_pp_r: [0.1], mu_pw_s: [0.1], e_pp: [0.1], e_pw: [0.1]}
  - name: chute
    rig: chute
    response: remaining_mass
    vary: {mu_pp_s: [0.1], mu_pp_r: [0.1], mu_pw_s: [0.1], mu_pw_r: [0.05], e_pp: [0.1], e_pw: [0.1]}

# Geometries never used for calibration.
validation:
  - {name: silo_dry, rig: silo, response: mass_flow_rate, material: dry, target: {lab: silo_dry.mass_flow_rate}}
  - {name: silo_moist, rig: silo, response: mass_flow_rate, material: moist, target: {lab: silo_moist.mass_flow_rate}}
  - {name: chute_dry, rig: chute, response: remaining_mass, material: dry, target: {lab: chute_dry.remaining_mass}}
  - {name: chute_moist, rig: chute, response: remaining_mass, material: moist, target: {lab: chute_moist.remaining_mass}}
