# Sit to stand from an armchair: hands on the armrests and hip on the seat, then the hip lifts
# off onto feet and hands, then the hands let go and the robot stands on its feet alone.
name: chair_sit_to_stand
description: JVRC-1 stands up from an armchair, pushing on both armrests.
robot: ../robots/jvrc1/robot.yaml
environment: ../environments/chair.yaml

phases:
  - name: seated
    contacts:
      - {point: hip_bottom, surface: seat.top, at: [0.07, 0.0]}
      - {point: l_foot, surface: ground.top, kind: planar, at: [0.17, 0.096], yaw: 0.0}
      - {point: r_foot, surface: ground.top, kind: planar, at: [0.17, -0.096], yaw: 0.0}
      - {point: l_hand, surface: left_armrest.top, force_max: 200.0,
         region: {name: left_grip, samples: 3}}
      - {point: r_hand, surface: right_armrest.top, force_max: 200.0,
         region: {name: right_grip, samples: 3}}
    nominal:
      - base: {position: [0.0, 0.0, 0.387]}
        joints: {L_HIP_P: -1.57, R_HIP_P: -1.57, L_KNEE: 2.45, R_KNEE: 2.45,
                 L_ANKLE_P: -0.88, R_ANKLE_P: -0.88,
                 WAIST_P: 0.5,                    # leaning forward: centre of mass above the feet
                 L_SHOULDER_P: 0.4, R_SHOULDER_P: 0.4, L_ELBOW_P: -1.5, R_ELBOW_P: -1.5}
    costs:
      orientation: {WAIST_R_S: 10.0, base_link: 10.0}
      collision: {weight: 1.0e3, margin: 0.01}

  - name: hands_and_feet
    contacts:
      - {point: l_foot, surface: ground.top, kind: planar, at: [0.17, 0.096], yaw: 0.0}
      - {point: r_foot, surface: ground.top, kind: planar, at: [0.17, -0.096], yaw: 0.0}
      - {point: l_hand, surface: left_armrest.top, force_max: 200.0,
         region: {name: left_grip, samples: 3}}
      - {point: r_hand, surface: right_armrest.top, force_max: 200.0,
         region: {name: right_grip, samples: 3}}
    nominal:
      - like: seated
        base: {position: [0.05, 0.0, 0.43], rpy: [0.0, 0.3, 0.0]}
    costs:
      orientation: {WAIST_R_S: 5.0}
      keep_out:
        - {point: hip_bottom, axis: z, min: 0.35, weight: 100.0}   # off the seat
        - {point: hip_bottom, axis: x, min: 0.06, weight: 100.0}   # over the seat's edge
      collision: {weight: 1.0e3, margin: 0.01}
    on_torque_limit: {raise: {orientation.WAIST_R_S: 0.3}}

  - name: standing
    contacts:
      - {point: l_foot, surface: ground.top, kind: planar, at: [0.17, 0.096], yaw: 0.0}
      - {point: r_foot, surface: ground.top, kind: planar, at: [0.17, -0.096], yaw: 0.0}
    nominal:
      - base: {position: [0.11, 0.0, 0.82]}
        joints: {L_HIP_P: -0.3, R_HIP_P: -0.3, L_KNEE: 0.6, R_KNEE: 0.6,
                 L_ANKLE_P: -0.3, R_ANKLE_P: -0.3, L_SHOULDER_P: 0.0, R_SHOULDER_P: 0.0,
                 L_ELBOW_P: -0.3, R_ELBOW_P: -0.3}
    costs:
      orientation: {WAIST_R_S: 10.0, base_link: 10.0}
      collision: {weight: 1.0e3, margin: 0.01}

transitions:
  - from: seated
    to: hands_and_feet
    motions:
      - {release: hip_bottom, retreat: 0.03, duration: 1.5}
    done_when: {force_above: {l_foot: 150.0, r_foot: 150.0}}
  - from: hands_and_feet
    to: standing
    motions:
      - {release: l_hand, retreat: 0.04, duration: 1.0}
      - {release: r_hand, retreat: 0.04, duration: 1.0}
      - {move: pose, duration: 3.0}
    timeout: 20.0

success:
  final_contacts: {l_foot: ground.top, r_foot: ground.top}
  pelvis_height_min: 0.7
view: {yaw: 120.0, pitch: -15.0, distance: 2.4}
