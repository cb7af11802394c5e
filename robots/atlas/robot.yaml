# Atlas v5 (DRC Finals, 7-DoF arms) for contactplan. Frames are defined in atlas.urdf, which
# tools/make_atlas_urdf.py writes from shared/reference/atlas_v5_figures.yaml; placement of
# every named frame is documented in docs/robot-atlas.md.
name: atlas
urdf: atlas.urdf
base_link: pelvis
torso_link: utorso

points:
  pelvis_bottom: pelvis_bottom   # centre of the pelvis box bottom face (seat contact)
  chest: chest                   # torso box front face, 0.34 m above utorso (chest plate)
  l_torso_top: l_torso_top       # torso box top edge, left side, mid way (shoulder top)
  r_torso_top: r_torso_top
  l_torso_back_top: l_torso_back_top   # rear top corner of the backpack box, left side
  r_torso_back_top: r_torso_back_top   # (the torso's highest point when bent forward)
  l_wrist: l_wrist               # underside of the forearm, 3 cm before the wrist joint
  r_wrist: r_wrist
  l_forearm: l_forearm           # underside of the forearm, mid way elbow-wrist
  r_forearm: r_forearm
  l_elbow: l_elbow               # olecranon: outer point of the elbow bend
  r_elbow: r_elbow
  l_knee: l_knee                 # front of the knee
  r_knee: r_knee
  l_foot_toe: l_foot_toe         # toe tip on the sole plane
  r_foot_toe: r_foot_toe
  l_hand_mount: l_hand_mount     # hand tool mount (end face of the hand box)
  r_hand_mount: r_hand_mount

feet:
  l_foot:
    link: l_foot
    sole: l_foot_sole
    toe: l_foot_toe
    corners: [l_foot_c_fl, l_foot_c_fr, l_foot_c_br, l_foot_c_bl]
  r_foot:
    link: r_foot
    sole: r_foot_sole
    toe: r_foot_toe
    corners: [r_foot_c_fl, r_foot_c_fr, r_foot_c_br, r_foot_c_bl]

hands:
  l_hand: l_hand_mount
  r_hand: r_hand_mount

# Gains that held a static stand in PyBullet at 1 kHz (shared/reference/emulator_notes.md).
# The ankles get a lower Kd than the other leg joints: an unloaded foot is light, and explicit
# damping at 1 kHz is unstable once Kd dt / I > 2 (Kd 30 rings). The controller further scales
# the ankle damping of a foot in the air (see contactplan/control/servo.py), where even Kd 10
# rang at 500 Hz on the ankle roll; a stance ankle keeps the full gains to hold the body.
servo:
  - {joints: "[lr]_leg_ak[xy]", kp: 3000.0, kd: 10.0}
  - {joints: "back_bk[xyz]|[lr]_leg_.*", kp: 3000.0, kd: 30.0}
  - {joints: "[lr]_arm_(shz|shx|ely|elx)", kp: 300.0, kd: 3.0}
  - {joints: "[lr]_arm_(uwy|mwx|lwy)|neck_ay", kp: 30.0, kd: 0.3}

soft_touchdown_kf: 0.3  # < 1: the emulated torque sensor reads the applied torque
