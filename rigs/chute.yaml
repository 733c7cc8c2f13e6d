# Chute flow (docs/rigs.md): validation in the dynamic regime.
rig: chute
description: >-
  The silo of silo.yaml (same fill) discharges onto a chute inclined at 37°,
  whose lower end carries two ledges protruding 8 mm that trap material. The
  run goes on until the silo is empty and the chute at rest. Response: the
  mass remaining on the chute (demflow-measure mass_in_region); the silo's
  mass flow rate is reported too.
# The canonical responses a run reports (checked against the campaign at plan).
responses: [remaining_mass, mass_flow_rate]
settings:
  # --- the silo and its fill (identical in silo.yaml and chute.yaml: the two rigs share one fill) ---
  scale: {default: 1.0, unit: "-", min: 0.05, max: 4.0, doc: "geometric scale factor of every dimension"}
  dt_factor: {default: 0.15, unit: "-", min: 0.001, max: 0.19, doc: "timestep as a fraction of the Rayleigh time"}
  dt: {default: 0.0, unit: s, min: 0.0, doc: "fixed timestep; 0 = dt_factor × Rayleigh time"}
  bin_x_mm: {default: 184.0, unit: mm, min: 1.0, doc: "bin side along which the hopper converges (docs/rigs.md: 184 mm)"}
  bin_y_mm: {default: 120.0, unit: mm, min: 1.0, doc: "bin side along the slot (docs/rigs.md: 120 mm)"}
  bin_height_mm: {default: 170.0, unit: mm, min: 1.0, doc: "bin height (docs/rigs.md)"}
  hopper_height_mm: {default: 130.0, unit: mm, min: 1.0, doc: "wedge hopper height (docs/rigs.md); its walls are planar from the bin edge to the slot (exact walls not in the text)"}
  slot_mm: {default: 20.0, unit: mm, min: 1.0, doc: "slot width (docs/rigs.md: 20 × 120 mm); keep it ≥ ~5 clump lengths or the outlet arches"}
  fill_level_dry_mm: {default: 75.0, unit: mm, min: 0.0, doc: "fill level above the bin–hopper transition, dry (docs/rigs.md)"}
  fill_level_moist_mm: {default: 60.0, unit: mm, min: 0.0, doc: "fill level above the transition, moist (docs/rigs.md)"}
  fill_overfill: {default: 1.1, unit: "-", min: 1.0, doc: "clumps inserted / clumps a packing fraction of 0.6 would fit below the fill level"}
  fill_max_time: {default: 2.0, unit: s, min: 0.01, doc: "maximum settling time of the fill"}
  fill_settle_ke_per_clump: {default: 2.8e-13, unit: J, min: 0.0, doc: "the fill has settled below this mean kinetic energy per clump"}
  fill_params: {default: {}, unit: "-", doc: "parameter values the fill uses instead of the run's; {} (default): the silo is a validation rig whose flow depends on the packing, so it fills with the run's own values"}
  # --- the discharge ---
  max_time: {default: 15.0, unit: s, min: 0.01, doc: "maximum simulated time after the gate opens (physical dry discharge ~7 s)"}
  empty_fraction: {default: 0.02, unit: "-", min: 0.0, max: 1.0, doc: "the silo counts as empty below this fraction of its initial mass"}
  sample_every: {default: 0.01, unit: s, min: 1.0e-5, doc: "interval of the time series (discharge.csv: silo mass, kinetic energy, wall forces)"}
  flow_window_lo: {default: 0.2, unit: "-", min: 0.0, max: 1.0, doc: "the mass flow rate is the slope between these fractions of the discharged mass"}
  flow_window_hi: {default: 0.8, unit: "-", min: 0.0, max: 1.0, doc: "upper end of the flow-rate window"}
  # --- the chute (its dimensions are not in the text) ---
  chute_angle_deg: {default: 37.0, unit: deg, min: 1.0, max: 89.0, doc: "inclination to the horizontal (docs/rigs.md)"}
  chute_length_mm: {default: 300.0, unit: mm, min: 1.0, doc: "chute length along the slope (not in the text)"}
  chute_width_mm: {default: 150.0, unit: mm, min: 1.0, doc: "chute width; wider than the 120 mm slot (not in the text)"}
  chute_wall_mm: {default: 50.0, unit: mm, min: 1.0, doc: "height of the side walls (not in the text)"}
  chute_drop_mm: {default: 60.0, unit: mm, min: 0.0, doc: "height of the slot above the chute surface at the slot centre (not in the text)"}
  chute_back_mm: {default: 40.0, unit: mm, min: 0.0, doc: "the chute's upper end lies this far behind the slot centre (not in the text)"}
  ledge_mm: {default: 8.0, unit: mm, min: 0.1, doc: "ledge protrusion (docs/rigs.md: 8 mm)"}
  ledge_spacing_mm: {default: 30.0, unit: mm, min: 1.0, doc: "distance of the second ledge up-slope from the one at the lower end (not in the text)"}
  settle_ke_per_clump: {default: 2.8e-13, unit: J, min: 0.0, doc: "the silo counts as empty once it holds less than empty_fraction and its last clumps have left it (or lie at rest in it below this mean translational kinetic energy per clump); the run then ends when the mean kinetic energy per clump is below this (the chute at rest)"}
presets:
  full: {}
  quick:
    # Sized for the quick campaign's ×2 coarse-grained clumps (8 mm long;
    # the particle model is the campaign's `particle: {scale: 2.0}`, never a
    # preset's). Each procedure shortcut below states its bias against the
    # full preset where it is measured, and "not yet measured" where not.
    # The silo of silo.yaml's quick preset (its 40 mm slot is twice the
    # lab's; bias against the full preset not yet measured).
    scale: 0.4
    dt_factor: 0.19
    slot_mm: 100.0
    fill_max_time: 0.5
    fill_settle_ke_per_clump: 2.0e-10
    # The quick silo empties in ~0.3 s: 5 ms samples put ~30 points in the
    # 20–80 % window of the flow-rate fit.
    sample_every: 0.005
    max_time: 4.0
    # What stays on the chute is a wedge behind the ledges whose surface
    # stands at the material's angle of repose θ_r: it reaches h/tan(37° − θ_r)
    # up-slope of a ledge h high, ~19 h for the ~34° of the default quick
    # material. The ledges must trap a ×2 clump (8 mm × 0.4 = 3.2 mm would
    # not), so the quick chute keeps the full chute's 8 mm ledges, 30 mm
    # apart, on its full 300 mm length (× 0.4 = 750, 20, 75 below): the wedge
    # (measured: ~190 mm, retained 0.20 of 0.46 kg) then ends on the chute.
    # A 120 mm chute with 10 mm ledges filled up to its closed upper end, so
    # the chute's length and end wall, not the ledges, set the remaining mass.
    # Bias against the full preset: not yet measured.
    chute_length_mm: 750.0
    ledge_mm: 20.0
    ledge_spacing_mm: 75.0
    settle_ke_per_clump: 2.0e-10
