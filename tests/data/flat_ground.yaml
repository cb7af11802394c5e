# A flat floor with a low step: a small scene for fast planner tests.
name: flat_ground
ground: {height: 0.0, friction: 0.8}
bodies:
  - {name: step, shape: box, size: [0.4, 0.6, 0.1], position: [0.35, 0.0, 0.05], friction: 0.8}
regions:
  step_area: {surface: step.top, center: [0.0, 0.0], size: [0.1, 0.1]}
