# maglev demo (`maglev demo`, `maglev scenario run`): the main job as a scenario on plant time.
# Rest, levitate, wait until z has settled at its set-point, then a step of each axis held 0.5 s
# and back, land, and the Fig. 15 targets as the verdict. The schema: docs/scenarios.md.
scenario: demo
description: levitate, a step of every axis and back, land
events:
  - at: 0.2s
    levitate: {}
  - after: 0.3s        # lift-off ramps the reference over 0.5 s
    wait_until: {topic: pose/truth, axis: z, within: 2um, of: setpoint, for: 0.2s, timeout: 3s}
  - after: 0.3s
    step: {axis: x, value: 100um}
  - after: 0.5s
    step: {axis: x, value: 0um}
  - after: 0.5s
    step: {axis: y, value: 100um}
  - after: 0.5s
    step: {axis: y, value: 0um}
  - after: 0.5s
    step: {axis: z, value: 100um}
  - after: 0.5s
    step: {axis: z, value: 0um}
  - after: 0.5s
    step: {axis: roll, value: 1mrad}
  - after: 0.5s
    step: {axis: roll, value: 0mrad}
  - after: 0.5s
    step: {axis: pitch, value: 1mrad}
  - after: 0.5s
    step: {axis: pitch, value: 0mrad}
  - after: 0.5s
    step: {axis: yaw, value: 1mrad}
  - after: 0.5s
    step: {axis: yaw, value: 0mrad}
  - after: 0.5s
    land: {}
  - after: 0.8s
    end: {}
expect:                # the paper's Fig. 15 (tests/closed_loop/test_step_response.py's targets)
  all:
    settling_ms: {max: 110}
    overshoot_pct: {max: 2}
    rise_ms: {min: 30, max: 80}
    peak_current_a: {max: 2.0}   # the amplifiers' current_limit_a
  x:
    precision_true: {max: 1.2}   # um (the paper: +-1 um)
  y:
    precision_true: {max: 1.2}   # um (the paper: +-1 um)
  z:
    precision_true: {max: 1.2}   # um (the paper: +-1 um)
  roll:
    precision_true: {max: 30}    # urad
  pitch:
    precision_true: {max: 30}    # urad
  yaw:
    precision_true: {max: 30}    # urad
expect_for:            # with `--law lqg`: the model-based law's targets (docs/physics.md s. 6.5)
  lqg:
    all:
      settling_ms: {max: 30}
      peak_current_a: {max: 2.0}
    x:
      overshoot_pct: {max: 1}
      precision_true: {max: 0.30}  # um
    y:
      overshoot_pct: {max: 1}
      precision_true: {max: 0.22}  # um
    z:
      overshoot_pct: {max: 1}
      precision_true: {max: 0.15}  # um
    # the rotations' overshoot in one run is the largest excursion of the Hall noise through
    # the move filter (0.9-1.35 % over seeds, the law's own below 0.1 %: physics.md s. 6.5);
    # tests/closed_loop/test_beyond_paper.py holds it to 1 % on the offline loop
    roll:
      precision_true: {max: 4}     # urad
    pitch:
      precision_true: {max: 4}     # urad
    yaw:
      precision_true: {max: 6}     # urad
