# Double cell (docs/rigs.md): verifies μ_pp,s and μ_pp,r (needs μ_pw,s
# calibrated: the walls matter). LIGGGHTS twin: appendix B.3.
rig: double_cell
description: >-
  Two perspex chambers in a slab, one above the other (upper 500 × 396 mm,
  lower 700 × 396 mm, both 100 mm deep); the upper cell, filled level to 50 mm
  (the double-cell fill, a shared state), drains through a gate in the middle
  of its floor that opens instantly. Responses: the drained angle left in the
  upper cell and the poured angle of the heap in the lower cell, each the mean
  of both sides (demflow-measure double_cell_angles).
# The canonical responses a run reports (checked against the campaign at plan).
responses: [drained_angle, poured_angle]
settings:
  scale: {default: 1.0, unit: "-", min: 0.05, max: 4.0, doc: "geometric scale factor of every dimension (cells, depth, gate, fill height)"}
  dt_factor: {default: 0.15, unit: "-", min: 0.001, max: 0.19, doc: "timestep as a fraction of the Rayleigh time"}
  dt: {default: 0.0, unit: s, min: 0.0, doc: "fixed timestep; 0 = dt_factor × Rayleigh time"}
  upper_width_mm: {default: 500.0, unit: mm, min: 1.0, doc: "upper chamber width (docs/rigs.md)"}
  lower_width_mm: {default: 700.0, unit: mm, min: 1.0, doc: "lower chamber width (docs/rigs.md)"}
  upper_height_mm: {default: 396.0, unit: mm, min: 1.0, doc: "upper chamber height (docs/rigs.md)"}
  lower_height_mm: {default: 396.0, unit: mm, min: 1.0, doc: "lower chamber height (docs/rigs.md)"}
  depth_mm: {default: 100.0, unit: mm, min: 1.0, doc: "chamber depth (docs/rigs.md)"}
  gate_width_mm: {default: 50.0, unit: mm, min: 1.0, doc: "gate width in the upper floor (not in the text: 12 clump lengths, wide enough not to arch)"}
  fill_height_mm: {default: 50.0, unit: mm, min: 1.0, doc: "fill level of the upper cell (docs/rigs.md: 50 mm; 130 mm also tested physically)"}
  fill_overfill: {default: 1.1, unit: "-", min: 1.0, doc: "clumps inserted / clumps a packing fraction of 0.6 would fit below the fill level"}
  fill_max_time: {default: 1.5, unit: s, min: 0.01, doc: "maximum settling time of the fill"}
  fill_settle_ke_per_clump: {default: 2.8e-13, unit: J, min: 0.0, doc: "the fill has settled below this mean kinetic energy per clump"}
  fill_params: {default: {mu_pp_s: 0.5, mu_pp_r: 0.5, ed_a: 0.0, ed_c: 0.0}, unit: "-", doc: "parameter values the fill uses instead of the run's (the framework's provisional frictions, dry; B.3 starts from one saved fill); {} = fill with the run's values"}
  settle_time: {default: 5.0, unit: s, min: 0.01, doc: "maximum time after the gate opens (B.3: 500 000 steps of 1e-5 s)"}
  settle_ke_per_clump: {default: 2.8e-13, unit: J, min: 0.0, doc: "the run ends when the mean kinetic energy per clump is below this"}
  surface_cell_mm: {default: 0.0, unit: mm, min: 0.0, doc: "height-map bin width of the angle measurement; 0 = the spheres' mean diameter D[4,3]"}
  surface_min_points: {default: 8, unit: "-", min: 3, doc: "fewest surface bins a flank fit accepts"}
presets:
  full: {}
  quick:
    # Sized for the quick campaign's ×2 coarse-grained clumps (8 mm long;
    # the particle model is the campaign's `particle: {scale: 2.0}`, never a
    # preset's). Each procedure shortcut below states its bias against the
    # full preset where it is measured, and "not yet measured" where not.
    scale: 0.5
    dt_factor: 0.19
    # A 25 mm deep, 25 mm thin slab of 8 mm clumps would be no slope at all:
    # the quick cell keeps 50 mm of fill and a 6-clump gate after scaling.
    # Bias of the half-size cells (250 × 198 mm, 30 mm deep against the
    # lab's 100 mm) against the full preset: not yet measured.
    fill_height_mm: 100.0
    depth_mm: 60.0
    gate_width_mm: 100.0
    fill_max_time: 0.6
    fill_settle_ke_per_clump: 2.0e-10
    # The gate-open run drains in ~1 s, but a tail of single clumps rolls
    # off the drained flanks and through the gate until ~1.7 s (upper-cell
    # mass still changing by ~a clump per 0.1 s at 1.5 s, the old maximum):
    # 2.5 s lets it settle; it stops when settled, not at the maximum.
    settle_time: 2.5
    settle_ke_per_clump: 2.0e-10
    # The drained flanks span ~35 mm of the 20–80 % height window: 4 mm bins
    # (half a ×2 clump) give them 8 points.
    surface_cell_mm: 4.0
    surface_min_points: 6
