# Jenike wall shear tester (docs/rigs.md): calibrates μ_pw,s (stage 1).
# LIGGGHTS twin: appendix B.2 (and its ring-fill restart).
rig: wall_shear
description: >-
  A perspex shear ring (95 mm × 15 mm) resting on a perspex liner plate is
  filled to overflowing and scraped level (the ring fill, a shared state);
  for each of four hanger loads a lid of particle material, force-controlled
  by a servo, presses the sample down and the liner moves horizontally under
  the fixed ring. Normal and shear force on the liner are recorded against
  displacement; the steady-window means per load give τ–σ and the wall
  friction angle φ_w = atan(slope) (demflow-measure wall_friction).
# The canonical responses a run reports (checked against the campaign at plan).
responses: [wall_friction_angle]
settings:
  scale: {default: 1.0, unit: "-", min: 0.05, max: 4.0, doc: "geometric scale factor of ring and liner; the loads scale with the ring area (scale²) so that the stresses stay those of the lab"}
  dt_factor: {default: 0.15, unit: "-", min: 0.001, max: 0.19, doc: "timestep as a fraction of the Rayleigh time"}
  dt: {default: 0.0, unit: s, min: 0.0, doc: "fixed timestep; 0 = dt_factor × Rayleigh time"}
  ring_diameter_mm: {default: 95.0, unit: mm, min: 1.0, doc: "internal diameter of the shear ring (docs/rigs.md)"}
  ring_depth_mm: {default: 15.0, unit: mm, min: 1.0, doc: "depth of the shear ring (docs/rigs.md)"}
  liner_margin_mm: {default: 20.0, unit: mm, min: 1.0, doc: "liner extent beyond the ring on every side (not in the text; more than the shear travel)"}
  ring_segments: {default: 96, unit: "-", min: 8, doc: "facets around the ring"}
  fill_overfill: {default: 1.3, unit: "-", min: 1.0, doc: "clumps inserted / clumps a packing fraction of 0.6 would fit in the ring"}
  fill_max_time: {default: 1.0, unit: s, min: 0.01, doc: "maximum settling time of the ring fill"}
  fill_settle_ke_per_clump: {default: 2.8e-13, unit: J, min: 0.0, doc: "the fill has settled when the mean kinetic energy per clump is below this (the dissertation's 1e-8 J over ~36 000 clumps)"}
  fill_params: {default: {mu_pp_s: 0.1, mu_pp_r: 0.1, mu_pw_s: 0.1, ed_a: 0.0, ed_c: 0.0}, unit: "-", doc: "parameter values the ring fill uses instead of the run's: low frictions pour a dense sample, as the Jenike procedure consolidates the sample (twisting the cover under load) so that it fails along the liner; poured with the provisional 0.5/0.5 the loose sample shears inside itself (quick ring, μ_pw,s = 0.47: φ_w 19.4° loose, 24.3° dense, atan 25.2°). One fill serves every μ_pw,s of stage 1 and the verification; {} = fill with the run's values"}
  load_1_N: {default: 14.72, unit: N, min: 0.01, doc: "first hanger load, 1.5 kg (docs/rigs.md)"}
  load_2_N: {default: 34.34, unit: N, min: 0.01, doc: "second hanger load, 3.5 kg"}
  load_3_N: {default: 53.96, unit: N, min: 0.01, doc: "third hanger load, 5.5 kg"}
  load_4_N: {default: 73.58, unit: N, min: 0.01, doc: "fourth hanger load, 7.5 kg"}
  load_count: {default: 4, unit: "-", min: 2, max: 4, doc: "how many of the four loads are run: 4 (the dissertation), 3 (the first three) or 2 (the lightest and the heaviest)"}
  lid_friction: {default: -1.0, unit: "-", min: -1.0, doc: "sliding friction between the lid and the particles; -1 = the lid is particle material (B.2), so it grips with μ_pp,s"}
  lid_rolling_friction: {default: 0.0, unit: "-", min: 0.0, doc: "least rolling friction between the lid and the particles (used with lid_friction ≥ 0)"}
  lid_gap_mm: {default: 1.0, unit: mm, min: 0.0, doc: "gap between the top of the sample and the lid when it is placed"}
  servo_v_max: {default: 10.0, unit: m/s, min: 0.001, doc: "servo maximum speed (B.2: vel_max 10); capped below skin/(2Δt)"}
  compress_time: {default: 0.2, unit: s, min: 0.001, doc: "time the lid presses before the liner starts to move"}
  shear_speed: {default: 0.00042, unit: m/s, min: 1.0e-6, doc: "liner speed (B.2: 25 mm/min; the lab's 2.5 mm/min ×10, cited as insensitive up to ×1000)"}
  window_from_mm: {default: 3.0, unit: mm, min: 0.0, doc: "start of the steady window of displacement (docs/rigs.md: 3–4 mm)"}
  window_to_mm: {default: 4.0, unit: mm, min: 0.01, doc: "end of the steady window"}
  shear_extra_mm: {default: 0.2, unit: mm, min: 0.0, doc: "the liner moves this far past the window's end"}
  sample_every_mm: {default: 0.01, unit: mm, min: 1.0e-5, doc: "displacement between recorded samples"}
presets:
  full: {}
  quick:
    # Sized for the quick campaign's ×2 coarse-grained clumps (8 mm long;
    # the particle model is the campaign's `particle: {scale: 2.0}`, never a
    # preset's). Each procedure shortcut below states its bias against the
    # full preset where it is measured, and "not yet measured" where not.
    # The ring: the lab's 95 mm ring is 12 ×2 clump lengths across, but its
    # 15 mm depth would hold under two: a sample of ×2 clumps needs ≥ 5–10
    # particle sizes across its depth (the rule of direct shear testing,
    # e.g. ASTM D3080: specimen ≥ 6 × and ≥ 10 × the largest particle in
    # depth and diameter; the full preset's 4 mm clumps in the lab ring are
    # 3.75 lengths deep). The quick ring keeps the lab's diameter (11.9
    # lengths) and stresses (scale 1: the lab's loads on the lab's area) and
    # is 40 mm deep: 5 clump lengths, 6.7 large-sphere diameters, ~1 900
    # clumps. Bias of the deeper sample against the 15 mm ring: not yet
    # measured (the wall friction angle is the liner's τ/σ slope, which the
    # sample's own weight, ~6 N under 14.7–73.6 N loads, offsets equally in
    # both; the deeper sample carries more of the load on the ring wall).
    ring_depth_mm: 40.0
    dt_factor: 0.19
    fill_max_time: 0.5
    # ×8 heavier clumps: the pipes' 2.0e-10 J per clump.
    fill_settle_ke_per_clump: 2.0e-10
    compress_time: 0.05
    # ×70 the full preset's 25 mm/min (×700 the lab's 2.5 mm/min): inside
    # the ×100–×1000 of the lab's speed that the dissertation cites as
    # changing the angle insignificantly. Bias against the full preset's
    # 0.42 mm/s: not yet measured here. The shear force still builds up
    # until 3 mm, so the window stays at 3–4 mm.
    shear_speed: 0.03
    # Two loads (the lightest and the heaviest) instead of four: the slope of
    # τ–σ through two points; bias not yet measured.
    load_count: 2
    sample_every_mm: 0.02
    ring_segments: 64
