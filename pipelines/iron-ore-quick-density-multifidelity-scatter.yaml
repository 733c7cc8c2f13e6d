# Density stage at two fidelities, with the full cup's seed scatter stated
# (170 kg/m³: the residual σ of the full-only stage, iron-ore-quick-density-full.yaml,
# 167.7 with 2 dof; the default, the quick fit's 19.6, understates it).
# The quick campaign's particle model (the iron-ore clump x2) and its
# density stage alone, with the other parameters fixed at the quick
# campaign's calibrated values (docs/PERFORMANCE.md, session 5): the
# bulk-density stage at the quick preset corrected by 2 full-preset points (issue 14, item 4b; docs/PERFORMANCE.md,
# "Multi-fidelity stages").
campaign: iron-ore-quick-density-multifidelity-scatter
engine: embedded
seed: 10007
particle:
  scale: 2.0
  spheres:
    - {center: [0.0, 0.0, 0.0], radius: 1.5e-3}
    - {center: [2.0e-3, 0.0, 0.0], radius: 0.5e-3}
lab:
  drop_pp:     {kind: drop_test, file: lab/iron-ore/drop_test_particle_particle.csv}
  drop_pw:     {kind: drop_test, file: lab/iron-ore/drop_test_particle_wall.csv}
  incline_dry: {kind: inclined_plane, file: lab/iron-ore/inclined_plane_dry.csv}
  bulk_small:  {kind: bulk_density, file: lab/iron-ore/bulk_density_small_container.csv}
parameters:
  E_particle:  {literature: 1.0e7}
  E_wall:      {literature: 1.0e7}
  nu_particle: {literature: 0.24}
  nu_wall:     {literature: 0.37}
  e_pp:        {lab: drop_pp.e}
  e_pw:        {lab: drop_pw.e}
  mu_pw_r:     {lab: incline_dry.mu_r}
  mu_pw_s:     {literature: 0.458}
  mu_pp_s:     {literature: 0.457}
  mu_pp_r:     {literature: 0.886}
  rho_p:       {stage: density}
  ed_a:        {literature: 0}
  ed_c:        {literature: 0}
rigs:
  bulk_density: {preset: full}
stages:
  - name: density
    calibrates: [rho_p]
    material: dry
    design: {levels: [3000, 4500, 6000, 7500]}
    responses:
      - {rig: bulk_density, response: bulk_density, target: {lab: bulk_small.bulk_density}}
    fit: {order: 1}
    fidelity: {design: quick, correct: full, points: 2, scatter: 170}
