# A chair for docs/task-spec.md's tutorial: a seat block, a backrest and a right armrest.
name: chair_with_armrest
ground: {height: 0.0, friction: 0.8}
bodies:
  # under the pelvis only (x in [-0.15, 0.10]), so the thighs ahead of it stay clear
  - {name: seat, shape: box, size: [0.25, 0.40, 0.417], position: [-0.025, 0.0, 0.2085]}
  - {name: backrest, shape: box, size: [0.05, 0.40, 0.50], position: [-0.40, 0.0, 0.70],
     obstacle: true}
  # top 0.65 m above the ground, under the right forearm of the seated robot
  - {name: armrest, shape: box, size: [0.30, 0.08, 0.05], position: [0.33, -0.32, 0.625],
     friction: 0.6}
regions:
  armrest_pad: {surface: armrest.top, center: [-0.04, 0.0], size: [0.10, 0.03]}
