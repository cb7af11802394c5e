# The first two phases of the car egress (tasks/car_egress.yaml): seated on the jig, put the
# right foot out onto the egress platform. A short, real execution test: a swing with soft
# touchdown and guarded landing, carried by the hip, the left foot and both wrists.
name: seated_foot_out
robot: ../../robots/atlas/robot.yaml
environment: ../../environments/polaris_ranger.yaml
phases:
  - name: sit
    contacts:
      # 3 cm forward of the jig's centre (the box still covers the whole jig top): tuned when
      # a lip stood 2 cm behind the pelvis box, which the hip, yawing 0.17 rad as the right
      # foot goes out, rode onto (docs/environment-polaris-ranger.md, known limits)
      - {point: pelvis_bottom, surface: seat_jig.top, at: [0.03, 0.0]}
      - {point: l_foot, surface: floor_pan.top, kind: planar, yaw: 0.0, at: [0.03, -0.25]}
      - {point: r_foot, surface: floor_pan.top, kind: planar, yaw: 0.0, at: [0.03, -0.478]}
      - {point: l_wrist, surface: dash_bar.top}
      - {point: r_wrist, surface: seat_frame.top}
    nominal:
      - base: {position: [0.03, 0.0, 1.02]}
        joints: {l_leg_hpy: -1.5559, r_leg_hpy: -1.5559, l_leg_kny: 2.15, r_leg_kny: 2.15,
                 l_leg_aky: -0.55, r_leg_aky: -0.55,   # feet pulled back under the knees
                 l_arm_shz: -0.8794, l_arm_shx: -0.9613, l_arm_ely: 0.8316, l_arm_elx: 2.2358,
                 r_arm_shz: -0.78, r_arm_shx: 1.2708, r_arm_ely: 2.6873, r_arm_elx: -1.3021}
    costs:
      orientation: {utorso: 10.0, pelvis: 10.0, l_foot: 5.0, r_foot: 5.0}
      contact_force: {l_wrist: 1.0e-5, r_wrist: 1.0e-5}
      keep_out:                                # the paper's geometry costs
        - {point: l_knee, axis: x, max: 0.5, weight: 100.0}     # left knee behind the dash
        - {point: l_elbow, axis: z, min: 1.0, weight: 10.0}     # elbows up, off the seat
        - {point: r_elbow, axis: z, min: 1.0, weight: 10.0}
      collision: {weight: 1.0e4, margin: 0.01}
  - name: right_foot_out
    contacts:
      - {point: pelvis_bottom, surface: seat_jig.top, at: [0.03, 0.0]}
      - {point: l_foot, surface: floor_pan.top, kind: planar, yaw: 0.0, at: [0.03, -0.25]}
      - point: r_foot
        kind: planar
        surface: platform.top
        anchor: r_foot_toe
        region: {name: platform_toe_area, samples: 3, skip: 1}
      - {point: l_wrist, surface: dash_bar.top}
      - {point: r_wrist, surface: seat_frame.top}
    nominal:
      - joints: {r_leg_hpx: -0.4, r_leg_hpz: -0.3}
    costs:
      orientation: {utorso: 10.0, pelvis: 10.0, l_foot: 5.0, r_foot: 5.0}
      contact_force: {l_wrist: 1.0e-5, r_wrist: 1.0e-5}
      keep_out:                                # the paper's geometry costs
        - {point: l_knee, axis: x, max: 0.5, weight: 100.0}     # left knee behind the dash
        - {point: l_elbow, axis: z, min: 1.0, weight: 10.0}     # elbows up, off the seat
        - {point: r_elbow, axis: z, min: 1.0, weight: 10.0}
      collision: {weight: 1.0e4, margin: 0.01}
transitions:
  - from: sit
    to: right_foot_out
    motions:                                   # right foot out over the door sill
      - {swing: r_foot, clearance: 0.08, duration: 3.0, touchdown: soft}
      - {move: pose, duration: 2.0}
    done_when: {force_above: {r_foot: 100.0}}
success:
  final_contacts: {pelvis_bottom: seat_jig.top, l_foot: floor_pan.top, r_foot: platform.top}
  only_final_contacts: false
view: {yaw: -20.0, pitch: -15.0, distance: 2.8}
