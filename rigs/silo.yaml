# Silo discharge (docs/rigs.md): validation in the quasi-static regime.
rig: silo
description: >-
  A bin 184 × 120 mm, 170 mm high, over a wedge hopper 130 mm high converging
  to a 20 × 120 mm slot closed by a gate, filled to 75 mm (dry) or 60 mm
  (moist) above the transition (the silo fill, a shared state). The gate opens
  instantly; the mass remaining in the silo is recorded until it is empty.
  Responses: mass flow rate = |slope| of a line fitted to the middle of the
  discharge (demflow-measure mass_flow_rate); particle snapshots at full, ¾,
  ½, ¼ and ⅛.
# The canonical responses a run reports (checked against the campaign at plan).
responses: [mass_flow_rate]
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
  settle_ke_per_clump: {default: 2.8e-13, unit: J, min: 0.0, doc: "once the silo holds less than empty_fraction, clumps left in it count as hung up (at rest) below this mean translational kinetic energy per clump; the run ends when the silo holds nothing or only such clumps and nothing is still falling from the outlet"}
presets:
  full: {}
  quick:
    # Sized for the quick campaign's ×2 coarse-grained clumps (8 mm long;
    # the particle model is the campaign's `particle: {scale: 2.0}`, never a
    # preset's). Each procedure shortcut below states its bias against the
    # full preset where it is measured, and "not yet measured" where not.
    scale: 0.4
    dt_factor: 0.19
    # 100 mm × 0.4 = 40 mm = 5 lengths of the ×2 clump: the smallest slot
    # that does not arch. The outlet is then twice the lab's 20 mm in a bin
    # 0.4 the lab's size, so the flow rate is not the lab's rig's: bias
    # against the full preset not yet measured (against the lab: the quick
    # campaign's silo came out +72 % dry, docs/PERFORMANCE.md).
    slot_mm: 100.0
    fill_max_time: 0.5
    fill_settle_ke_per_clump: 2.0e-10
    # The quick silo empties in ~0.3 s: 5 ms samples put ~30 points in the
    # 20–80 % window of the flow-rate fit.
    sample_every: 0.005
    max_time: 3.0
    settle_ke_per_clump: 2.0e-10
