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

# The procedure (docs/rigs.md, "Rig files"): both engines run it.
procedure:
  derived:
    cup_radius: "0.5 * if(container == 'large', large_diameter_mm, small_diameter_mm) * 1e-3 * scale"
    cup_depth: "if(container == 'large', large_depth_mm, small_depth_mm) * 1e-3 * scale"
    overfill: "if(container == 'large', large_overfill, small_overfill)"
    cup_volume: "pi * cup_radius * cup_radius * cup_depth"
    # As many clumps as fill the cup `overfill` times at a packing fraction
    # of 0.6, poured at a rate that keeps B.1's pour time: `insert_rate`
    # counts clumps of B.1's volume (radii 1.5 and 0.5 mm) at scale 1, so the
    # pour delivers the same volume per second whatever the particle model.
    count: "ceil(overfill * 0.6 * cup_volume / clump_volume)"
    b1_clump_volume: "4 / 3 * pi * (1.5e-3^3 + 0.5e-3^3)"
    rate: "insert_rate * scale^3 * b1_clump_volume / clump_volume"
    pour_time: "count / rate"
    pour_radius: "max(pour_radius_mm * 1e-3 * scale, 1.2 * clump_length)"
    pour_bottom: "pour_zmin_mm * 1e-3 * scale"
    pour_top: "max(pour_zmax_mm * 1e-3 * scale, pour_bottom + 3 * clump_length)"
    margin: "2 * clump_length"
    sweep: "2 * (cup_radius + margin)"
    # The blade reaches from the rim to above the pour region, taller than
    # any heap the pour can build.
    blade_top: "pour_top + clump_length"
    fallen: "-cup_depth - 2 * clump_length"
  domain:
    min: ["-cup_radius - 3 * margin", "-cup_radius - 3 * margin", fallen]
    max: ["cup_radius + 3 * margin", "cup_radius + 3 * margin", "blade_top + 2 * clump_length"]
  # Material that falls past the cup leaves the rig.
  remove_below: fallen
  walls:
    - name: cup
      mesh:
        - cylinder: {base: [0, 0, "-cup_depth"], radius: cup_radius, height: cup_depth, segments: cup_segments, closed_bottom: true}
  steps:
    - insert:
        region: {cylinder: {center: [0, 0, 0], radius: pour_radius, z_min: pour_bottom, z_max: pour_top}}
        count: count
        rate: rate
        velocity: [0, 0, "-pour_velocity"]
        stream: 1
    - run: {phase: pour, time: "pour_time + 0.02"}
    - run: {phase: settle, time: settle_time, settle: {ke_per_clump: settle_ke_per_clump, min_time: 0.02}}
    # A vertical plate across the cup (y), lower edge at the rim, starting
    # beside the cup at −x and sweeping to +x.
    - add_wall:
        name: blade
        mesh:
          - rectangle: {corner: ["-cup_radius - margin", "-cup_radius - margin", 0], u: [0, "2 * (cup_radius + margin)", 0], v: [0, 0, blade_top], nu: 8, nv: 2}
        motion: {linear: {velocity: [blade_speed, 0, 0]}}
    - run: {phase: scrape, time: "sweep / blade_speed"}
    # What the blade pushed over the rim falls past the cup.
    - remove_wall: blade
    - run: {phase: final_settle, time: final_settle_time, settle: {ke_per_clump: settle_ke_per_clump, min_time: 0.02}}
  series:
    cup_mass_kg: {mass_in_cylinder: {centre: [0, 0], radius: cup_radius, z_min: "-cup_depth", z_max: 0}}
    pile_top_m: top_of_particles
    blade_x_m: {wall_position: {wall: blade, axis: x, start: "-cup_radius - margin"}}
  measure:
    bulk_density:
      unit: kg/m³
      doc: "mass of the clumps whose centre of mass lies inside the cup / cup volume"
      method:
        bulk_density: {centre: [0, 0], radius: cup_radius, z_min: "-cup_depth", z_max: 0}
