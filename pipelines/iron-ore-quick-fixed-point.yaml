# The quick campaign with fixed-point iteration of the framework (issue 19,
# docs/campaign.md "Fixed-point iteration") and the stage-coupling sweep:
# stage 1 (wall shear) simulates with the provisional mu_pp_s = mu_pp_r =
# 0.5 and rho_p = 3609 that stages 2 and 3 later calibrate; the rounds
# re-run the coupled stages with the calibrated values until no value moves
# by more than 0.5 sigma, at most three rounds. Everything else is
# iron-ore-quick.yaml unchanged, so round 0 shares its cache entries.
# Measured: docs/PERFORMANCE.md, "Fixed-point iteration on the quick rigs".
# The iron-ore campaign at quick settings: the stages, lab data and checks
# of iron-ore.yaml with every rig on its `quick` preset (rigs/<rig>.yaml:
# scaled geometry, faster procedures, looser stop criteria), so that the
# whole campaign (five stages, verification of each, silo and chute
# validation) runs end to end on 2 cores (`-j 2`).
#
# WHAT THE VALUES ARE VALID FOR. Every rig simulates one particle model,
# the ×2 coarse-grained clump below (radii 3 mm + 1 mm, 8 mm long, 8× the
# volume and mass of the dissertation's clump). The calibrated set holds for
# that model only (box 4): for a plant simulation that uses ×2 clumps, not
# for the dissertation's 1.5 mm + 0.5 mm clump (pipelines/iron-ore.yaml).
# It is also biased by the quick rigs' procedure shortcuts (a 0.8-scale
# pipe, a 30 mm/s lift against the lab's 5 mm/s, a 32 mm deep bulk cup, a
# faster wall shear; each stated with what is measured of its bias in its
# rigs/<rig>.yaml quick preset): the quick values are a fast end-to-end
# check of the campaign, not a calibration to quote for the material.
#
# The quick rigs are coarse (pipe heaps 5–7 ×2 particle sizes tall against
# the ~10 a repose measurement wants); their responses are offset from the
# full rigs', so some designs below are shifted or widened so that the lab
# targets lie inside the simulated response ranges, and the one-at-a-time
# sensitivity study is left to iron-ore.yaml.
# Schema: docs/campaign.md. Paths are relative to this file.
campaign: iron-ore-quick
engine: embedded
seed: 10007

# Box 4: the dissertation's clump of two touching spheres (r 1.5 mm at the
# origin, r 0.5 mm at 2 mm on x), coarse-grained ×2: every centre and radius
# doubled, in every rig (a rig preset may change procedure and geometry,
# never the particle). `demflow params` prints the model with the set.
particle:
  scale: 2.0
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

# Rig settings, passed to the engine as they are (quick presets).
rigs:
  bulk_density:   {preset: quick}
  wall_shear:     {preset: quick}
  full_pipe:      {preset: quick}
  split_pipe:     {preset: quick}
  double_cell:    {preset: quick}
  inclined_plane: {preset: quick}
  silo:           {preset: quick}
  chute:          {preset: quick}

# Fixed-point iteration (issue 19, docs/campaign.md): the wall-shear stage
# simulates with the provisional mu_pp_s = mu_pp_r = 0.5 and rho_p = 3609,
# the friction stage with the provisional rho_p, adhesion with ed_c = 0;
# uncomment to re-run the coupled stages with the calibrated values until
# they stop moving by more than tolerance x sigma. Cost: every round
# re-runs all five stages (35 simulations, ~0.41 CPU-h by `demflow plan`'s
# estimate at this commit: at most 1.24 CPU-h for three rounds, next to
# 0.66 CPU-h for the whole campaign); runs whose inputs did not move keep
# their cache entries, and a round that is not needed runs nothing.
# `demflow plan` lists the rounds and their state.
fixed_point: {max_rounds: 3, tolerance: 0.5}
# The coupling sweep (each stage's response vs the provisional values it
# used, before paying for rounds): 10 simulations, ~0.12 CPU-h estimated.
coupling: {step: 0.1}

# Box 5, in the order of Table 5.1.
stages:
  - name: wall_friction
    calibrates: [mu_pw_s]
    material: dry
    design: {levels: [0.2, 0.4, 0.6, 0.9]}
    responses:
      - {rig: wall_shear, response: wall_friction_angle, target: {lab: wall_shear.wall_friction_angle}}
    fit: {order: 2}

  - name: friction
    calibrates: [mu_pp_s, mu_pp_r]
    material: dry
    # On the quick pipes (0.8 scale, heaps ~6 and ~5 particle sizes tall) a
    # CCD centred at μ_pp,s = 1.2, μ_pp,r = 1.0 gave full pipe 37.7–42.1°
    # and split pipe 19.4–25.3°, both rising with μ_pp,r only (sliding
    # friction saturated above ~0.8): the 36° target lay below it and
    # μ_pp,s was not identifiable there. The dissertation's CCD (0.18–1.02
    # in both) put both targets inside, but the solution came out at
    # μ_pp,r = 0.86 ± 0.19 in one realisation and just beyond 1.02 in
    # another (the heaps' run-to-run noise is ~1.5–2.5°), so μ_pp,r's range
    # is widened upwards: ±1 levels 0.45–1.25, axial 0.28–1.42.
    design: {ccd: {lower: [0.3, 0.45], upper: [0.9, 1.25], round: 2}}
    responses:
      - {rig: full_pipe, response: repose_angle, target: {lab: full_pipe.repose_angle}}
      - {rig: split_pipe, response: repose_angle, target: {lab: split_dry.repose_angle}}
    fit: {surface: 2}

  - name: density
    calibrates: [rho_p]
    material: dry
    # The quick cup's packing has been measured between 0.23 (one ×2 clump
    # deep, μ_pp = 1.2/1.0) and 0.47 (μ_pp = 0.5/0.75): these levels reach
    # the 1833 kg/m³ target for any packing in 0.24–0.61.
    design: {levels: [3000, 4500, 6000, 7500]}
    responses:
      - {rig: bulk_density, response: bulk_density, target: {lab: bulk_small.bulk_density}}
    fit: {order: 1}

  - name: adhesion
    calibrates: [ed_a]
    material: moist
    design: {levels: [0, 8000, 16000, 24000]}
    responses:
      - {rig: inclined_plane, response: sliding_angle, target: {lab: incline_moist.sliding_angle}}
    fit: {order: 1}

  - name: cohesion
    calibrates: [ed_c]
    material: moist
    # At quick fidelity the moist split pipe responds to ED_c only at the
    # low end: from the dry 21° (ED_c = 0, calibrated in stage 2) to ~24° by
    # 25 kJ/m³, then barely (both engines, same input, 3 seeds: +1.0° and
    # −0.2° from 25 to 150 kJ/m³, seed scatter ±1.3°; at 250 kJ/m³ the
    # column no longer slumps). Over 25–250 kJ/m³ single LIGGGHTS runs
    # happened to fall (25.1° to 21.2°) and missed the 25° target, so the
    # design spans the rising part, from no cohesion up. The quick ED_c is
    # weakly determined; the full rigs are needed for more.
    design: {levels: [0, 20000, 40000, 60000, 80000]}
    responses:
      - {rig: split_pipe, response: repose_angle, target: {lab: split_moist.repose_angle}}
    fit: {order: 1}

# Each calibration rig rerun at the calibrated values.
verification:
  - {name: bulk_small, rig: bulk_density, response: bulk_density, target: {lab: bulk_small.bulk_density}}
  - {name: bulk_large, rig: bulk_density, response: bulk_density, settings: {container: large, scale: 0.5}, target: {lab: bulk_large.bulk_density}}
  - {name: wall_friction, rig: wall_shear, response: wall_friction_angle, target: {lab: wall_shear.wall_friction_angle}}
  - {name: full_pipe, rig: full_pipe, response: repose_angle, target: {lab: full_pipe.repose_angle}}
  - {name: split_pipe, rig: split_pipe, response: repose_angle, target: {lab: split_dry.repose_angle}}
  - {name: double_cell_drained, rig: double_cell, response: drained_angle, target: {lab: dc_drained.repose_angle}}
  - {name: double_cell_poured, rig: double_cell, response: poured_angle, target: {lab: dc_poured.repose_angle}}
  - {name: split_pipe_moist, rig: split_pipe, response: repose_angle, material: moist, target: {lab: split_moist.repose_angle}}

# Geometries never used for calibration.
validation:
  - {name: silo_dry, rig: silo, response: mass_flow_rate, material: dry, target: {lab: silo_dry.mass_flow_rate}}
  - {name: silo_moist, rig: silo, response: mass_flow_rate, material: moist, target: {lab: silo_moist.mass_flow_rate}}
  - {name: chute_dry, rig: chute, response: remaining_mass, material: dry, target: {lab: chute_dry.remaining_mass}}
  - {name: chute_moist, rig: chute, response: remaining_mass, material: moist, target: {lab: chute_moist.remaining_mass}}
