# Inclined plane, single particle (docs/rigs.md): calibrates ED_a (stage 4);
# dry, the onset is near atan(μ_pw,s). LIGGGHTS twin: appendix B.6.
rig: inclined_plane
description: >-
  A perspex plate, horizontal at first; one clump is dropped onto it and comes
  to rest, then the plate turns about a horizontal axis (y) in its surface with
  a period of 300 s (1.2 °/s). Response: the tilt at which sustained sliding
  begins (demflow-measure sliding_onset).
# The canonical responses a run reports (checked against the campaign at plan).
responses: [sliding_angle]
settings:
  dt_factor: {default: 0.15, unit: "-", min: 0.001, max: 0.2, doc: "timestep as a fraction of the Rayleigh time (the engine refuses > 0.2)"}
  dt: {default: 0.0, unit: s, min: 0.0, doc: "fixed timestep; 0 = dt_factor × Rayleigh time"}
  plate_length_mm: {default: 200.0, unit: mm, min: 20.0, doc: "plate length along the slope (not in the text; B.6's domain is 400 mm wide)"}
  plate_width_mm: {default: 100.0, unit: mm, min: 10.0, doc: "plate width across the slope (not in the text)"}
  settle_time: {default: 0.5, unit: s, min: 0.01, doc: "time for the clump, laid on the plate, to come to rest before the plate turns (B.6: 50 000 steps of 1e-5 s)"}
  period: {default: 300.0, unit: s, min: 1.0, doc: "period of the plate's rotation (300 s = 1.2 °/s, timed from the physical device)"}
  max_tilt_deg: {default: 60.0, unit: deg, min: 1.0, max: 89.0, doc: "the run stops (with an error) when the clump has not slid by this tilt"}
  mu_pw_r: {default: 1.0, unit: "-", min: 0.0, doc: "particle–wall rolling friction in this rig: B.6 sets it to 1.0 so that the clump slides and does not roll; the campaign's mu_pw_r is not used"}
  sample_every_deg: {default: 0.02, unit: deg, min: 0.001, doc: "tilt between recorded samples"}
  threshold_mm: {default: 0.4, unit: mm, min: 0.001, doc: "displacement along the plate that counts as motion (a tenth of the clump)"}
  start_fraction: {default: 0.25, unit: "-", min: 0.001, max: 0.99, doc: "displacement, as a fraction of threshold_mm, below which the clump still counts as at rest when back-tracking to the onset: 0.1 mm, above the elastic creep of the contact springs (~1 µm per degree with adhesion), and reached ~0.1 s after true slip begins (< 0.4° at 3.6 °/s)"}
  stop_after_mm: {default: 4.0, unit: mm, min: 0.1, doc: "the run ends once the clump has slid this far past the onset detection"}
presets:
  full: {}
  quick:
    # The clump is the campaign's particle model (the quick campaign's ×2
    # clump): SJKR adhesion (force = ED_a × contact area) and the clump's
    # weight scale differently with size, so an ED_a calibrated on ×2 clumps
    # holds for ×2 clumps only, like every calibrated value.
    # 3.6 °/s: the onset lags the true start by < 0.2° (displacement grows
    # as t³ after the friction angle is passed), well inside the 1° budget;
    # an estimate, not yet measured against the 1.2 °/s of the full preset.
    period: 100.0
    settle_time: 0.2
