# Bulk density cup (docs/rigs.md): calibrates ρ_p (stage 3); the large
# container verifies it. LIGGGHTS twin: appendix B.1.
rig: bulk_density
description: >-
  Pour clumps in one steady stream into a perspex cup until it overflows, let
  settle, sweep a vertical blade whose lower edge lies at the rim across the
  cup, let settle. Material that falls past the cup is removed. Response: mass
  of the clumps whose centre of mass lies inside the cup / cup volume
  (demflow-measure bulk_density).
# The canonical responses a run reports (checked against the campaign at plan).
responses: [bulk_density]
settings:
  container: {default: small, unit: "-", choices: [small, large], doc: "small: the calibration cup; large: the verification container"}
  scale: {default: 1.0, unit: "-", min: 0.05, max: 4.0, doc: "geometric scale factor of the container, the pour region and the blade"}
  dt_factor: {default: 0.15, unit: "-", min: 0.001, max: 0.19, doc: "timestep as a fraction of the Rayleigh time (the engine refuses > 0.2)"}
  dt: {default: 0.0, unit: s, min: 0.0, doc: "fixed timestep; 0 = dt_factor × Rayleigh time"}
  small_diameter_mm: {default: 95.0, unit: mm, min: 1.0, doc: "small cup internal diameter (docs/rigs.md)"}
  small_depth_mm: {default: 8.49, unit: mm, min: 1.0, doc: "small cup depth: 95 mm × 8.49 mm reproduces the measured 6.01715e-5 m³ (the printed 12 mm does not; B.1 puts the floor 9 mm below the rim)"}
  large_diameter_mm: {default: 94.0, unit: mm, min: 1.0, doc: "large container internal diameter (docs/rigs.md)"}
  large_depth_mm: {default: 140.0, unit: mm, min: 1.0, doc: "large container depth (9.71569e-4 m³)"}
  small_overfill: {default: 1.9, unit: "-", min: 1.0, doc: "clumps poured / clumps a packing fraction of 0.6 would fit in the small cup (B.1 pours 4 000 for a cup that holds ~2 100)"}
  large_overfill: {default: 1.25, unit: "-", min: 1.0, doc: "the same for the large container: a deep container overflows with less excess"}
  insert_rate: {default: 7500.0, unit: 1/s, min: 1.0, doc: "pour rate at scale 1 in clumps of B.1's volume (14.66 mm³) per second (B.1: 7 500 per second); the rig pours the same volume per second whatever the campaign's particle model (×2 clumps: an eighth as many) and scale³ as much at geometry scale `scale`, so the pour takes as long"}
  pour_radius_mm: {default: 30.0, unit: mm, min: 1.0, doc: "radius of the vertical pour cylinder (B.1: 30 mm)"}
  pour_zmin_mm: {default: 20.0, unit: mm, min: 1.0, doc: "bottom of the pour cylinder above the rim (B.1: 20 mm)"}
  pour_zmax_mm: {default: 70.0, unit: mm, min: 2.0, doc: "top of the pour cylinder above the rim (B.1: 70 mm)"}
  pour_velocity: {default: 0.001, unit: m/s, min: 0.0, doc: "initial downward speed of the poured clumps (B.1: 1 mm/s)"}
  settle_time: {default: 0.47, unit: s, min: 0.0, doc: "maximum settling time after the pour (B.1: settle until 1 s)"}
  blade_speed: {default: 0.16, unit: m/s, min: 0.001, doc: "speed of the scraping blade (B.1: 0.16 m/s)"}
  final_settle_time: {default: 0.3, unit: s, min: 0.0, doc: "maximum settling time after the scrape (B.1: until 2 s)"}
  settle_ke_per_clump: {default: 0.0, unit: J, min: 0.0, doc: "settling ends early when the mean kinetic energy per clump falls below this; 0 = run the fixed times of B.1"}
  cup_segments: {default: 96, unit: "-", min: 8, doc: "facets around the cup (chord error < 0.03 % of the radius at 96)"}
presets:
  full: {}
  quick:
    # Sized for the quick campaign's ×2 coarse-grained clumps (8 mm long;
    # the particle model is the campaign's `particle: {scale: 2.0}`, never a
    # preset's). Each procedure shortcut below states its bias against the
    # full preset where it is measured, and "not yet measured" where not.
    dt_factor: 0.19
    # The small cup is 8.49 mm deep: about one ×2 clump (8 mm), a
    # wall-dominated single layer that packs at ~0.3. The quick cup keeps the
    # calibration cup's 95 mm diameter (12 clump lengths) and is 32 mm deep
    # (4 lengths), so floor, wall and the scraped surface bound a bulk.
    # Measured at ρ_p = 3609: 1741, 1743, 1745 kg/m³ (seeds 10007, 1, 2),
    # packing 0.483 (the one-layer cup: ~1013–1048, 0.28). That is the bias
    # of the quick cup against the lab's cup at ×2 clumps (−40 %: one layer
    # measures the wall, not a bulk); against the lab cup with the full
    # preset's 4 mm clumps (two layers): not yet measured.
    # Ladder, session 5 (docs/fidelity.md; `demflow fidelity bulk_density
    # --vary small_depth_mm=8.49,16,32 --seeds 3 --particle-scale 2`): 989 ±
    # 41, 1418 ± 6, 1739 ± 13 kg/m³ at 8.49, 16, 32 mm, CPU ×1, ×2.1, ×5.1.
    small_depth_mm: 32.0
    # The deeper cup needs less excess to stand above its rim everywhere
    # after the pour (B.1's 1.9 is for a cup one to two clumps deep).
    small_overfill: 1.3
    # B.1's pour time (~0.4 s) for the ×3.8 larger cup volume: 30 000/s
    # at scale 1 is 3 750 ×2 clumps per second.
    insert_rate: 30000.0
    # Shorter settling and a 2.5× faster blade (0.4 against B.1's 0.16 m/s):
    # bias not yet measured.
    settle_time: 0.3
    blade_speed: 0.4
    final_settle_time: 0.2
    # The dissertation's 1e-8 J over ~2 800 clumps of the small cup is 3.5e-12
    # J per clump; the ×8 heavier clumps settle to about the same speeds at
    # ×8 the energy, and the quick run accepts ten times that.
    settle_ke_per_clump: 3.0e-10
    cup_segments: 48
