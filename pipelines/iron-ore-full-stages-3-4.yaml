# Stages 3 and 4 of iron-ore.yaml at the dissertation's settings (issue 13,
# item 5: the full-fidelity runs, measured), decoupled from stages 1 and 2
# so that they run in under an hour on 2 cores: the bulk-density cup
# (4 runs) and the moist inclined plane (7 runs) at their `full` presets,
# with the dissertation's clump (1.5 + 0.5 mm, scale 1).
#
# WHAT THE VALUES ARE VALID FOR. The friction values these stages need
# come from stages 1 and 2, which have not run at full fidelity (70+ CPU-h):
# here μ_pp,s = μ_pp,r = 0.5 are the framework's provisional values (as in
# iron-ore.yaml) and μ_pw,s = 0.458 is the quick campaign's (a ×2 clump).
# So ρ_p and ED_a below calibrate the full rigs for those friction values,
# not the material; what this campaign measures is the full rigs' cost and
# behaviour, next to the cost model's prediction. Adhesion uses the
# provisional ρ_p = 3609 (iron-ore.yaml) rather than stage 3's value, so the
# two stages are independent and either can be re-run alone.
# Measured: docs/PERFORMANCE.md, "Full-fidelity stages 3 and 4".
campaign: iron-ore-full-stages-3-4
engine: embedded
seed: 10007
particle:
  spheres:
    - {center: [0.0, 0.0, 0.0], radius: 1.5e-3}
    - {center: [2.0e-3, 0.0, 0.0], radius: 0.5e-3}
lab:
  drop_pp:       {kind: drop_test, file: lab/iron-ore/drop_test_particle_particle.csv}
  drop_pw:       {kind: drop_test, file: lab/iron-ore/drop_test_particle_wall.csv}
  incline_dry:   {kind: inclined_plane, file: lab/iron-ore/inclined_plane_dry.csv}
  incline_moist: {kind: inclined_plane_moist, file: lab/iron-ore/inclined_plane_moist.csv}
  bulk_small:    {kind: bulk_density, file: lab/iron-ore/bulk_density_small_container.csv}
parameters:
  E_particle:  {literature: 1.0e7}
  E_wall:      {literature: 1.0e7}
  nu_particle: {literature: 0.24}
  nu_wall:     {literature: 0.37}
  e_pp:        {lab: drop_pp.e}
  e_pw:        {lab: drop_pw.e}
  mu_pw_r:     {lab: incline_dry.mu_r}
  mu_pw_s:     {literature: 0.458}
  mu_pp_s:     {literature: 0.5}
  mu_pp_r:     {literature: 0.5}
  rho_p:       {stage: density, provisional: 3609}
  ed_a:        {stage: adhesion}
  ed_c:        {literature: 0}
rigs:
  bulk_density:   {preset: full}
  inclined_plane: {preset: full}
stages:
  - name: adhesion
    calibrates: [ed_a]
    material: moist
    design: {levels: [0, 5000, 10000, 15000, 20000, 25000, 30000]}
    responses:
      - {rig: inclined_plane, response: sliding_angle, target: {lab: incline_moist.sliding_angle}}
    fit: {order: 1}
  - name: density
    calibrates: [rho_p]
    material: dry
    design: {levels: [2000, 3000, 4000, 5000]}
    responses:
      - {rig: bulk_density, response: bulk_density, target: {lab: bulk_small.bulk_density}}
    fit: {order: 1}
