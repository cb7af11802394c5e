# Stand, then squat with the right foot sampled on a step: a small two-phase task for tests.
name: squat_on_step
robot: ../../robots/atlas/robot.yaml
environment: flat_ground.yaml
phases:
  - name: stand
    contacts:
      - {point: l_foot, surface: ground.top, kind: planar, at: [0.0, 0.12], yaw: 0.0}
      - {point: r_foot, surface: ground.top, kind: planar, at: [0.0, -0.12], yaw: 0.0}
    nominal:
      - base: {position: [-0.03, 0.0, 0.92]}
        joints: {l_leg_hpy: -0.2, r_leg_hpy: -0.2, l_leg_kny: 0.4, r_leg_kny: 0.4,
                 l_leg_aky: -0.2, r_leg_aky: -0.2, l_arm_shx: -1.2, r_arm_shx: 1.2}
    costs:
      orientation: {utorso: 10.0, pelvis: 10.0}
  - name: foot_on_step
    contacts:
      - {point: l_foot, surface: ground.top, kind: planar, at: [0.0, 0.12], yaw: 0.0}
      - point: r_foot
        surface: step.top
        kind: planar
        yaw: 0.0
        region: {name: step_area, samples: 4, skip: 1}
    nominal:
      - base: {position: [0.02, 0.0, 0.88]}
        joints: {r_leg_hpy: -0.9, r_leg_kny: 1.0, r_leg_aky: -0.2}
    costs:
      orientation: {utorso: 10.0, pelvis: 10.0}
      keep_out:
        - {point: r_knee, axis: z, max: 0.6, weight: 100.0}
transitions:
  - from: stand
    to: foot_on_step
    motions:
      - {swing: r_foot, clearance: 0.05, duration: 3.0, touchdown: soft}
    done_when: {force_above: {r_foot: 200.0}}
success:
  final_contacts: {l_foot: ground.top, r_foot: step.top}
  pelvis_height_min: 0.7
