# Passenger side of a Polaris Ranger XP 900-class utility vehicle with the DRC egress aids
# (seat jig, wooden bar on the dashboard, extended accelerator pedal, egress platform), as
# primitives. Every number and where it comes from: docs/environment-polaris-ranger.md.
#
# World frame: x = vehicle forward, y = left, z = up; origin on the ground below the centre
# of the seat jig's top face. The robot sits in the passenger seat facing +x and exits to its
# right (-y). The vehicle centreline is at y = +0.37; the passenger-side roll-cage line at
# y = -0.32. Box `size` is full extents, `position` the centre [m].
name: polaris_ranger
ground: {height: 0.0, friction: 0.8}

bodies:
  # --- cab floor and seat -------------------------------------------------------------------
  - name: floor_pan            # top (z = 0.40) is where the feet rest when seated
    shape: box
    size: [1.45, 1.31, 0.05]   # x -0.50..0.95, y -0.29..1.02, z 0.35..0.40
    position: [0.225, 0.365, 0.375]
    friction: 0.8
    color: [0.25, 0.25, 0.27, 1.0]
  - name: seat_base            # bench seat box under the jig (both seats)
    shape: box
    size: [0.45, 1.23, 0.42]   # x -0.35..0.10, y -0.28..0.95, z 0.40..0.82
    position: [-0.125, 0.335, 0.61]
    color: [0.15, 0.15, 0.15, 1.0]
  - name: seat_jig             # replaces the cushion; the pelvis bottom sits on its top (z 0.87)
    shape: box
    size: [0.14, 0.30, 0.05]   # x -0.07..0.07, y -0.15..0.15, z 0.82..0.87
    position: [0.0, 0.0, 0.845]
    friction: 1.0
    color: [0.85, 0.55, 0.15, 1.0]
  - name: seat_frame           # outboard hip bolster beside the hip; its top is a wrist contact
    shape: box
    size: [0.50, 0.06, 0.15]   # x -0.30..0.20, y -0.34..-0.28, z 0.75..0.90
    position: [-0.05, -0.31, 0.825]
    friction: 0.6
    color: [0.3, 0.3, 0.32, 1.0]
  - name: seat_back
    shape: box
    size: [0.06, 1.23, 0.65]   # x -0.33..-0.27, y -0.28..0.95, z 0.97..1.62
    position: [-0.30, 0.335, 1.295]
    color: [0.15, 0.15, 0.15, 1.0]

  # --- dashboard, bar and pedal -------------------------------------------------------------
  - name: dashboard            # in front of the knees; foot well below it (z < 0.65)
    shape: box
    size: [0.40, 1.22, 0.70]   # x 0.55..0.95, y -0.20..1.02, z 0.65..1.35 (ends 9 cm inboard
    position: [0.75, 0.41, 1.0]  # of the door line, so the right shin clears it on the way out)
    color: [0.2, 0.2, 0.22, 1.0]
  - name: dash_bar             # wooden bar on the dashboard: top = hand/wrist, back (-x) = chest
    shape: box
    size: [0.05, 0.90, 0.05]   # x 0.52..0.57 (3 cm proud of the dashboard), y -0.45..0.45, z 1.35..1.40
    position: [0.545, 0.0, 1.375]
    friction: 0.6
    color: [0.72, 0.52, 0.3, 1.0]
  - name: accel_pedal          # extended accelerator pedal in the passenger foot well
    shape: box
    size: [0.03, 0.08, 0.25]
    position: [0.69, -0.12, 0.54]
    rpy: [0.0, 0.5, 0.0]       # top tilted forward, like a pedal
    obstacle: true
    color: [0.7, 0.1, 0.1, 1.0]

  # --- roll cage (passenger side), all obstacles --------------------------------------------
  - name: rollcage_front_post
    shape: cylinder
    radius: 0.025
    length: 1.555              # z 0.35..1.905
    position: [0.90, -0.32, 1.1275]
    obstacle: true
    color: [0.1, 0.1, 0.1, 1.0]
  - name: rollcage_rear_post
    shape: cylinder
    radius: 0.025
    length: 1.555
    position: [-0.45, -0.32, 1.1275]
    obstacle: true
    color: [0.1, 0.1, 0.1, 1.0]
  - name: rollcage_roof_rail   # passenger-side top rail, front post to rear post
    shape: cylinder
    radius: 0.025
    length: 1.35
    position: [0.225, -0.32, 1.905]
    rpy: [0.0, 1.5707963267948966, 0.0]
    obstacle: true
    color: [0.1, 0.1, 0.1, 1.0]
  - name: rollcage_roof_front  # top cross bars, across the cab
    shape: cylinder
    radius: 0.025
    length: 1.38
    position: [0.90, 0.37, 1.905]
    rpy: [1.5707963267948966, 0.0, 0.0]
    obstacle: true
    color: [0.1, 0.1, 0.1, 1.0]
  - name: rollcage_roof_rear
    shape: cylinder
    radius: 0.025
    length: 1.38
    position: [-0.45, 0.37, 1.905]
    rpy: [1.5707963267948966, 0.0, 0.0]
    obstacle: true
    color: [0.1, 0.1, 0.1, 1.0]

  # --- egress platform outside the passenger side -------------------------------------------
  - name: platform             # top at the floor height (z 0.40), 1 cm gap to the floor pan
    shape: box
    size: [0.80, 0.60, 0.40]   # x 0.05..0.85, y -0.90..-0.30, z 0.0..0.40
    position: [0.45, -0.60, 0.20]
    friction: 0.8
    color: [0.55, 0.6, 0.45, 1.0]

regions:
  # Where the right toe lands when the seated robot puts its right foot out: world
  # x 0.42..0.58, y -0.64..-0.52, i.e. 0.37..0.49 m right of the seat jig's edge (y = -0.15).
  # Far enough right that the left sole (13 cm wide) later lands beside the right foot, fully
  # on the platform (left sole centre at y -0.38), and near enough that the seated right leg
  # reaches it without its thigh hitting the seat frame. Smaller than the paper's 0.2 x 0.2 m:
  # a larger square puts half its samples out of reach or under the left foot.
  # On platform.top, u = +x and v = +y from the platform's top centre (0.45, -0.60).
  platform_toe_area:
    surface: platform.top
    center: [0.05, 0.02]
    size: [0.16, 0.12]
