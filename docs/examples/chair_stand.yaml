# Stand up from a chair, pushing on the right armrest: the tutorial of docs/task-spec.md.
name: chair_stand
description: Sit, lift the pelvis off the seat with the right forearm on the armrest, stand.
robot: ../../robots/atlas/robot.yaml
environment: chair.yaml

phases:
  - name: sit
    contacts:
      - {point: pelvis_bottom, surface: seat.top, at: [0.025, 0.0]}
      - {point: l_foot, surface: ground.top, kind: planar, at: [0.272, 0.113], yaw: 0.0}
      - {point: r_foot, surface: ground.top, kind: planar, at: [0.272, -0.113], yaw: 0.0}
      - point: r_forearm
        surface: armrest.top
        force_max: 400.0
        region: {name: armrest_pad, samples: 4}
    nominal:
      - base: {position: [0.0, 0.0, 0.567]}
        joints: {l_leg_hpy: -1.57, r_leg_hpy: -1.57, l_leg_kny: 2.05, r_leg_kny: 2.05,
                 l_leg_aky: -0.48, r_leg_aky: -0.48,
                 l_arm_shx: -1.5708, r_arm_shx: 1.5708, l_arm_elx: 1.57, r_arm_elx: -1.57,
                 l_arm_ely: 1.57, r_arm_ely: 1.57}
    costs:
      orientation: {utorso: 10.0}

  - name: lift_off
    contacts:
      - {point: l_foot, surface: ground.top, kind: planar, at: [0.272, 0.113], yaw: 0.0}
      - {point: r_foot, surface: ground.top, kind: planar, at: [0.272, -0.113], yaw: 0.0}
      - point: r_forearm
        surface: armrest.top
        force_max: 400.0
        region: {name: armrest_pad, samples: 4}
    nominal:
      - like: sit
        base: {position: [0.10, 0.0, 0.62], rpy: [0.0, 0.3, 0.0]}
        joints: {back_bky: 0.3}
    costs:
      orientation: {utorso: 5.0}
      keep_out:
        - {point: pelvis_bottom, axis: z, min: 0.45, weight: 100.0}
    on_torque_limit: {raise: {orientation.utorso: 0.3}}

  - name: stand
    contacts:
      - {point: l_foot, surface: ground.top, kind: planar, at: [0.272, 0.113], yaw: 0.0}
      - {point: r_foot, surface: ground.top, kind: planar, at: [0.272, -0.113], yaw: 0.0}
    nominal:
      - base: {position: [0.24, 0.0, 0.90]}
        joints: {l_leg_hpy: -0.2, r_leg_hpy: -0.2, l_leg_kny: 0.4, r_leg_kny: 0.4,
                 l_leg_aky: -0.2, r_leg_aky: -0.2, l_arm_shx: -1.2, r_arm_shx: 1.2}
    costs:
      orientation: {utorso: 10.0, pelvis: 10.0}

transitions:
  - from: sit
    to: lift_off
    motions:
      - {release: pelvis_bottom, retreat: 0.04, duration: 2.0}
    done_when: {force_above: {l_foot: 300.0, r_foot: 300.0}}
  - from: lift_off
    to: stand
    motions:
      - {release: r_forearm, retreat: 0.05, duration: 1.5}
      - {move: pose, duration: 4.0}
    timeout: 20.0

success:
  final_contacts: {l_foot: ground.top, r_foot: ground.top}
  pelvis_height_min: 0.8
