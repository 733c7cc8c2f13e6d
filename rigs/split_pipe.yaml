# Split pipe angle of repose (docs/rigs.md): stage 2 (dry) with the full pipe,
# stage 5 (moist, calibrates ED_c). LIGGGHTS twin: appendices B.5, B.7.
rig: split_pipe
description: >-
  From the pipe fill (shared with full_pipe), the pipe is removed instantly
  (the two halves pulled apart in the lab; the mesh deleted after a few
  steps in the simulation), the column slumps and settles. Response: the angle
  of repose of the heap as for the full pipe (demflow-measure repose_angle).
# The canonical responses a run reports (checked against the campaign at plan).
responses: [repose_angle]
settings:
  # --- the pipe fill (identical in full_pipe.yaml and split_pipe.yaml: the two rigs share one fill) ---
  scale: {default: 1.0, unit: "-", min: 0.05, max: 4.0, doc: "geometric scale factor of pipe and pedestal"}
  dt_factor: {default: 0.15, unit: "-", min: 0.001, max: 0.19, doc: "timestep as a fraction of the Rayleigh time (the engine refuses > 0.2)"}
  dt: {default: 0.0, unit: s, min: 0.0, doc: "fixed timestep; 0 = dt_factor × Rayleigh time"}
  pipe_diameter_mm: {default: 94.0, unit: mm, min: 1.0, doc: "internal diameter of the perspex pipe (docs/rigs.md)"}
  pipe_height_mm: {default: 140.0, unit: mm, min: 1.0, doc: "height of the pipe (docs/rigs.md)"}
  pedestal_diameter_mm: {default: 230.0, unit: mm, min: 1.0, doc: "diameter of the circular pedestal; material that reaches its edge falls off (docs/rigs.md)"}
  pipe_segments: {default: 96, unit: "-", min: 8, doc: "facets around the pipe (chord error 0.05 % of the radius at 96)"}
  fill_overfill: {default: 1.1, unit: "-", min: 1.0, doc: "clumps inserted / clumps a packing fraction of 0.6 would fit in the pipe: enough to overflow"}
  fill_max_time: {default: 1.5, unit: s, min: 0.01, doc: "maximum settling time of the pipe fill"}
  fill_settle_ke_per_clump: {default: 2.8e-13, unit: J, min: 0.0, doc: "the fill has settled when the mean kinetic energy per clump is below this (the dissertation's 1e-8 J over ~36 000 clumps)"}
  fill_params: {default: {mu_pp_s: 0.5, mu_pp_r: 0.5, ed_a: 0.0, ed_c: 0.0}, unit: "-", doc: "parameter values the pipe fill uses instead of the run's: the framework's provisional frictions, dry, as the dissertation saved one fill for every full-pipe, split-pipe and moist split-pipe run (B.4, B.5, B.7 all read pipefill_in.rsrt); {} = fill with the run's values, one fill per design point"}
  # --- the split ---
  split_delay: {default: 0.01, unit: s, min: 0.0, doc: "time before the pipe is removed (B.5: 1 000 steps of 1e-5 s)"}
  settle_time: {default: 1.5, unit: s, min: 0.0, doc: "maximum settling time after the split (B.5: until 150 000 steps)"}
  settle_ke_per_clump: {default: 2.8e-13, unit: J, min: 0.0, doc: "settling ends when the mean kinetic energy per clump is below this"}
  sectors: {default: 8, unit: "-", min: 1, max: 360, doc: "azimuthal sectors of the angle measurement"}
presets:
  full: {}
  quick:
    # Sized for the quick campaign's ×2 coarse-grained clumps (8 mm long;
    # the particle model is the campaign's `particle: {scale: 2.0}`, never a
    # preset's). Each procedure shortcut below states its bias against the
    # full preset where it is measured, and "not yet measured" where not.
    # The pipe fill of full_pipe.yaml's quick preset (see there: ×2 clumps,
    # 0.8 scale, ~2 200 clumps; the slumped heap is ~5 particle sizes tall).
    # Bias of the 0.8-scale pipe and of the looser settling (0.8 s at most,
    # 2.0e-10 J per clump) against the full preset: not yet measured.
    scale: 0.8
    dt_factor: 0.19
    fill_max_time: 0.6
    fill_settle_ke_per_clump: 2.0e-10
    pipe_segments: 48
    settle_time: 0.8
    settle_ke_per_clump: 2.0e-10
    sectors: 16
