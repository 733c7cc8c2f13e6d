# Full pipe angle of repose (docs/rigs.md): calibrates μ_pp,s and μ_pp,r with
# the split pipe (stage 2). LIGGGHTS twin: appendix B.4.
rig: full_pipe
description: >-
  From the pipe fill (a perspex pipe 94 mm × 140 mm on a 230 mm pedestal,
  filled to overflowing and scraped level; shared with split_pipe), lift the
  pipe vertically at 5 mm/s until it is clear of the material, remove it, let
  settle. Response: the poured angle of repose of the heap, the mean over
  azimuthal sectors of the flank fits (demflow-measure repose_angle).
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
  # --- the lift ---
  lift_speed: {default: 0.005, unit: m/s, min: 1.0e-5, doc: "pipe lift speed (docs/rigs.md: 5 mm/s, slow enough not to drag particles up)"}
  lift_max_time: {default: 40.0, unit: s, min: 0.01, doc: "the lift ends when the pipe's bottom clears the highest particle, or after this time"}
  settle_time: {default: 1.0, unit: s, min: 0.0, doc: "maximum settling time after the pipe is clear"}
  settle_ke_per_clump: {default: 2.8e-13, unit: J, min: 0.0, doc: "settling ends when the mean kinetic energy per clump is below this"}
  sectors: {default: 8, unit: "-", min: 1, max: 360, doc: "azimuthal sectors of the angle measurement"}
presets:
  full: {}
  quick:
    # Sized for the quick campaign's ×2 coarse-grained clumps (8 mm long;
    # the particle model is the campaign's `particle: {scale: 2.0}`, never a
    # preset's). Each procedure shortcut below states its bias against the
    # full preset where it is measured, and "not yet measured" where not.
    # ×2 clumps in a 0.8-scale pipe (75 mm × 112 mm, ~2 200 clumps): the
    # heap is ~7 particle sizes tall. At 0.6 scale (~900 clumps) it was 5,
    # with a 2–8° spread between sectors, and the friction pair's two noisy
    # surfaces never met; 0.8 costs ~2.4× the clumps. Larger (≥ 10 sizes,
    # the measurement's floor) would be ≥ 6× the clumps: beyond the quick
    # budget. Bias of the 0.8-scale pipe against the full 94 mm pipe: not yet
    # measured.
    scale: 0.8
    dt_factor: 0.19
    fill_max_time: 0.6
    # The ×8 heavier clumps: ×8 the dissertation's per-clump energy at the
    # same speeds, ×100 accepted for a quick run.
    fill_settle_ke_per_clump: 2.0e-10
    pipe_segments: 48
    # 6× the dissertation's 5 mm/s, for cost: the lift is ~85 % of a quick
    # full-pipe run (the pipe must clear a ~50 mm heap), and the quick
    # campaign's 10 full-pipe runs are over half its CPU time; at 20 mm/s
    # they alone took ~130 CPU-s each. Measured at 0.6 scale, μ_pp =
    # 0.6/0.6: 40.0° at 10 mm/s, 37.5° at 20 mm/s, 29.8° at 80 mm/s
    # (−0.25° per mm/s, then −0.13°): 30 mm/s flattens the heap by ~4–5°
    # against the lab's 5 mm/s (measured, extrapolated from 10 mm/s to 5;
    # one seed per speed), a bias the quick calibration absorbs into
    # μ_pp,s/μ_pp,r; the lift is ~6× shorter.
    # Ladder, session 5 (docs/fidelity.md; `demflow fidelity full_pipe
    # --vary lift_speed=0.005,0.01,0.03 --seeds 2 --set mu_pp_s=0.6 --set
    # mu_pp_r=0.6 --particle-scale 2`): 41.05° at 5 mm/s, −1.36 ± 0.67° at
    # 10 mm/s (0.56 of the CPU), −3.26 ± 2.51° at 30 mm/s (0.30 of the CPU).
    lift_speed: 0.03
    # Settling: 0.5 s at most and ×700 the full preset's per-clump energy
    # (×8 for the heavier clumps, ×100 accepted); bias not yet measured.
    settle_time: 0.5
    settle_ke_per_clump: 2.0e-10
    # 16 sectors of ~22°: the mean over more, narrower flank fits.
    sectors: 16
