# Rotating drum (docs/rigs.md, "Rotating drum"): the dynamic angle of repose
# at a set rotation rate, the most common commercial calibration test
# (GranuDrum-type drums). Written only as data: both engines run this file.
rig: drum
description: >-
  Fill a horizontal drum (axis y) to a volume fraction, let the bed settle,
  rotate the drum at a constant rate, and once the flow is steady measure the
  angle of the free surface in the drum's central slab, away from the end
  walls, at regular intervals; the response is the mean over the samples.
responses: [dynamic_angle]
settings:
  diameter_mm: {default: 100.0, unit: mm, min: 10.0, doc: "internal diameter (a bench drum: 25 clump lengths of the 4 mm iron-ore clump)"}
  width_mm: {default: 40.0, unit: mm, min: 5.0, doc: "internal axial length between the end walls (10 clump lengths)"}
  fill_fraction: {default: 0.35, unit: "-", min: 0.05, max: 0.6, doc: "bulk volume / drum volume, at an assumed packing fraction of 0.6 (a bed a little below the axis)"}
  rpm: {default: 10.0, unit: 1/min, min: 0.1, max: 60.0, doc: "rotation rate; 10 rpm in a 100 mm drum is Froude number ω²R/g = 0.0056, the rolling regime"}
  fill_time: {default: 0.5, unit: s, min: 0.01, doc: "time over which the clumps are inserted"}
  settle_time: {default: 1.0, unit: s, min: 0.0, doc: "maximum settling time after the fill"}
  settle_ke_per_clump: {default: 1.0e-9, unit: J, min: 0.0, doc: "the bed has settled when the mean kinetic energy per clump falls below this (0 = the full settle_time)"}
  spin_up_revolutions: {default: 0.5, unit: "-", min: 0.0, doc: "revolutions before the first sample: the bed lifts to its dynamic angle within a fraction of a turn in the rolling regime"}
  measure_revolutions: {default: 0.5, unit: "-", min: 0.01, doc: "revolutions over which the surface is sampled"}
  samples: {default: 10, unit: "-", min: 1, doc: "surface samples over the measuring time (the response is their mean; the details give their scatter)"}
  slab_margin: {default: 2.0, unit: clump lengths, min: 0.0, doc: "the measured slab stays this far from each end wall, whose friction holds the surface up"}
  flank_fraction: {default: 0.5, unit: "-", min: 0.1, max: 0.9, doc: "the fitted surface spans this fraction of the diameter about the axis (the ends curve against the wall)"}
  segments: {default: 96, unit: "-", min: 8, doc: "facets around the drum (chord error 0.05 % of the radius at 96)"}
  dt_factor: {default: 0.15, unit: "-", min: 0.001, max: 0.19, doc: "timestep as a fraction of the Rayleigh time"}
  dt: {default: 0.0, unit: s, min: 0.0, doc: "fixed timestep; 0 = dt_factor × Rayleigh time"}
presets:
  full: {}
  quick:
    # Procedure shortcuts only (the particle model is the campaign's). Bias
    # of each against the full preset: not yet measured (`demflow fidelity
    # drum --vary spin_up_revolutions=0.25,0.5 ...` once file rigs join the
    # ladder command).
    dt_factor: 0.19
    settle_ke_per_clump: 1.0e-8
    spin_up_revolutions: 0.25
    measure_revolutions: 0.25
    samples: 5
    segments: 48

procedure:
  derived:
    radius: "0.5 * diameter_mm * 1e-3"
    half_width: "0.5 * width_mm * 1e-3"
    # Clumps for the fill fraction at a packing fraction of 0.6.
    count: "ceil(fill_fraction * 0.6 * pi * radius^2 * (2 * half_width) / clump_volume)"
    revolution: "60 / rpm"
    margin: "slab_margin * clump_length"
  domain:
    min: ["-radius - 2 * clump_length", "-half_width - 2 * clump_length", "-radius - 2 * clump_length"]
    max: ["radius + 2 * clump_length", "half_width + 2 * clump_length", "radius + 2 * clump_length"]
  walls:
    # A cylinder along z with both ends closed, turned onto the y axis.
    - name: drum
      mesh:
        - cylinder: {base: [0, 0, "-half_width"], radius: radius, height: "2 * half_width", segments: segments, closed_bottom: true}
        - disc: {center: [0, 0, half_width], radius: radius, segments: segments}
      rotate: {origin: [0, 0, 0], axis: [1, 0, 0], angle_deg: 90}
  steps:
    # The clumps rain from a box in the drum's upper part (its corners lie
    # inside the drum: 0.6² + 0.7² < 1).
    - insert:
        region:
          box:
            min: ["-0.6 * radius", "-half_width + clump_length", "-0.2 * radius"]
            max: ["0.6 * radius", "half_width - clump_length", "0.7 * radius"]
        count: count
        rate: "count / fill_time"
        stream: 1
    - run: {phase: fill, time: "fill_time + 0.05"}
    - run: {phase: settle, time: settle_time, settle: {ke_per_clump: settle_ke_per_clump, min_time: 0.05}}
    # Right-handed about +y: the wall at −x rises, so the surface falls
    # towards +x.
    - motion: {wall: drum, motion: {rotate: {origin: [0, 0, 0], axis: [0, 1, 0], rpm: rpm}}}
    - run: {phase: spin_up, time: "spin_up_revolutions * revolution"}
    - run:
        phase: rotate
        time: "measure_revolutions * revolution"
        sample: [dynamic_angle]
        sample_every: "measure_revolutions * revolution / samples"
  measure:
    dynamic_angle:
      unit: deg
      doc: "dynamic angle of repose: the free surface's slope in the central slab, mean over the samples"
      method:
        flank_angle:
          x_range: ["-radius", radius]
          z_range: ["-radius", radius]
          y_range: ["-half_width + margin", "half_width - margin"]
          base_z: "-radius"
          flank: ["-flank_fraction * radius", "flank_fraction * radius"]
          descends: towards_plus_x
          lo_frac: 0.0
          hi_frac: 1.0
          min_height_particles: 5.0
