# An armchair: a seat slab on a post, a backrest and two armrests, for
# tasks/chair_sit_to_stand.yaml. Sized for JVRC-1 (robots/jvrc1/robot.yaml) seated with its
# pelvis origin at (0, 0, 0.387): hips at -1.57 rad, knees at 2.45 rad and ankles at -0.88 rad
# put the soles flat on the ground 0.17 m ahead of the pelvis (heels 0.054 m ahead, under the
# front of the seat, so that the centre of mass is above the feet), and the pelvis bottom
# (0.066 m below its origin) on the seat.
name: armchair
ground: {height: 0.0, friction: 0.8}
bodies:
  # under the pelvis only (x in [-0.19, 0.05]): the thighs ahead of it stay 1.6 cm clear
  - {name: seat, shape: box, size: [0.24, 0.40, 0.04], position: [-0.07, 0.0, 0.301],
     color: [0.55, 0.35, 0.2, 1.0]}
  # the seat's post stands behind the heels
  - {name: seat_post, shape: box, size: [0.12, 0.30, 0.281], position: [-0.11, 0.0, 0.1405],
     obstacle: true, color: [0.4, 0.3, 0.2, 1.0]}
  - {name: backrest, shape: box, size: [0.05, 0.40, 0.55], position: [-0.30, 0.0, 0.60],
     obstacle: true, color: [0.55, 0.35, 0.2, 1.0]}
  # tops 0.44 m above the ground (0.119 m above the seat), beside the thighs
  - {name: left_armrest, shape: box, size: [0.36, 0.08, 0.06], position: [0.12, 0.25, 0.41],
     color: [0.45, 0.3, 0.2, 1.0]}
  - {name: right_armrest, shape: box, size: [0.36, 0.08, 0.06], position: [0.12, -0.25, 0.41],
     color: [0.45, 0.3, 0.2, 1.0]}
regions:
  left_grip: {surface: left_armrest.top, center: [0.06, -0.01], size: [0.08, 0.02]}
  right_grip: {surface: right_armrest.top, center: [0.06, 0.01], size: [0.08, 0.02]}
