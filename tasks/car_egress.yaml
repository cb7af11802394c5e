# DRC car egress of the hydraulic Atlas (the reference paper's six phases), on the passenger
# side of a Polaris Ranger with the paper's aids: a seat jig fixing the hip, a bar on the
# dashboard, an egress platform, and the extended accelerator pedal as an obstacle.
#
# Numbers from the paper: the six phases and their contacts, 0.2 x 0.2 m Halton region for the
# right toe in phases 1-4, w1 = 1e4 and w2 = 1e1, w_d = 0.005 and Table I (the controller
# defaults), the knee and elbow geometry costs, the hand-force cost. Everything else (nominal
# poses, cost weights, fixed contact locations, timings) is our choice, commented where it
# matters. Sample count: the paper used 50; we use 40 per phase (right toe, phases 1-4 and
# the final stand, where the right foot stays where it landed) to keep `run` quick on two
# cores (raise `samples` to 50 for the paper's search; the plan is cached either way).
# From stand_up_inside on, obstacles are kept 5 cm away (collision margin) instead of 1 cm:
# the executed body deviates from the plan by a few centimetres and the cab roof is low.
# Ours, not the paper's: a lean_forward phase between its phases 1 and 2, a duck_under_rail
# phase half way through its phase 3 (the move right along the bar), a lean_out phase before
# the final stand (chest off the bar, crouched, the torso rolled out of the door under the
# roof rail), and the final stand keeps the right foot where it is (the left one lands beside
# it), so the robot never stands on one foot with its chest on the bar.
#
# World frame (environments/polaris_ranger.yaml): x forward, y left, z up; the robot sits
# facing +x and leaves to its right (-y).
name: car_egress
description: Get out of a utility vehicle onto an egress platform, using hip, chest, wrists
  and feet as contacts.
robot: ../robots/atlas/robot.yaml
environment: ../environments/polaris_ranger.yaml
phases:
  - name: sit
    contacts:
      - {point: pelvis_bottom, surface: seat_jig.top, at: [0.0, 0.0]}
      - {point: l_foot, surface: floor_pan.top, kind: planar, yaw: 0.0, at: [0.03, -0.25]}
      - {point: r_foot, surface: floor_pan.top, kind: planar, yaw: 0.0, at: [0.03, -0.478]}
      - {point: l_wrist, surface: dash_bar.top, at: [-0.02, 0.29]}   # rear edge of the bar
      - {point: r_wrist, surface: seat_frame.top, at: [0.22, 0.0]}   # front of the bolster
    nominal:
      - base: {position: [0.0, 0.0, 1.02]}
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
      - {point: pelvis_bottom, surface: seat_jig.top, at: [0.0, 0.0]}
      - {point: l_foot, surface: floor_pan.top, kind: planar, yaw: 0.0, at: [0.03, -0.25]}
      - point: r_foot
        kind: planar
        surface: platform.top
        anchor: r_foot_toe
        yaw: -0.15           # toes out a little, as the seated leg puts it; held to phase 4
        region: {name: platform_toe_area, samples: 40, skip: 1}
      - {point: l_wrist, surface: dash_bar.top, at: [-0.02, 0.29]}   # rear edge of the bar
      - {point: r_wrist, surface: seat_frame.top, at: [0.22, 0.0]}   # front of the bolster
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
  - name: lean_forward          # ours, between the paper's phases 1 and 2: the torso leans over
    contacts:                   # the thighs while the hip is still on the jig
      - {point: pelvis_bottom, surface: seat_jig.top, at: [0.0, 0.0]}
      - {point: l_foot, surface: floor_pan.top, kind: planar, yaw: 0.0, at: [0.03, -0.25]}
      - point: r_foot
        kind: planar
        surface: platform.top
        anchor: r_foot_toe
        yaw: -0.15           # toes out a little, as the seated leg puts it; held to phase 4
        region: {name: platform_toe_area, samples: 40, skip: 1}
    nominal:
      - base: {position: [0.02, 0.0, 1.01], rpy: [0.0, 0.1, 0.0]}   # pelvis rolled forward
        joints: {back_bky: 0.5, l_leg_hpy: -1.61, r_leg_hpy: -1.5, l_arm_shx: -1.3,
                 r_arm_shx: 1.3}
    costs:
      # the torso leans 0.6 rad over the thighs, as far as the support pose that follows
      # needs to bring the centre of mass over the feet; the pelvis can hardly tilt on the jig
      orientation: {utorso: 10.0, l_foot: 5.0, r_foot: 5.0}
      keep_out:
        - {point: l_knee, axis: x, max: 0.5, weight: 100.0}
      collision: {weight: 1.0e4, margin: 0.01}
  - name: stand_up_inside
    contacts:
      - {point: chest, surface: dash_bar.back}
      - {point: l_foot, surface: floor_pan.top, kind: planar, yaw: 0.0, at: [0.03, -0.25]}
      - point: r_foot
        kind: planar
        surface: platform.top
        anchor: r_foot_toe
        yaw: -0.15           # toes out a little, as the seated leg puts it; held to phase 4
        region: {name: platform_toe_area, samples: 40, skip: 1}
    nominal:
      - base: {position: [0.06, -0.04, 1.05], rpy: [0.0, 0.25, 0.0]}
        joints: {back_bky: 0.45, l_leg_hpy: -1.6, r_leg_hpy: -1.5, l_leg_kny: 1.7, r_leg_kny: 1.5,
                 l_leg_aky: -0.3, r_leg_aky: -0.3, r_leg_hpx: -0.35}
    costs:
      orientation: {utorso: 100.0, pelvis: 100.0, l_foot: 5.0, r_foot: 5.0}   # square, not rolled
      keep_out:                                # the paper's geometry costs
        - {point: l_knee, axis: x, max: 0.5, weight: 100.0}     # left knee behind the dash
        - {point: l_elbow, axis: z, min: 1.0, weight: 10.0}     # elbows up, off the seat
        - {point: r_elbow, axis: z, min: 1.0, weight: 10.0}
        # hip above the seat frame (top 0.90): moving right from a low hip drags the right
        # thigh across it (standing up straight, not already shifting right, measured better)
        - {point: pelvis_bottom, axis: z, min: 0.93, weight: 1.0e4}
        - {point: pelvis_bottom, axis: y, min: -0.05, weight: 1.0e4}   # straight up first
      collision: {weight: 1.0e4, margin: 0.05}
  - name: duck_under_rail
    contacts:
      - {point: chest, surface: dash_bar.back}
      - {point: l_foot, surface: floor_pan.top, kind: planar, yaw: 0.0, at: [0.03, -0.25]}
      - point: r_foot
        kind: planar
        surface: platform.top
        anchor: r_foot_toe
        yaw: -0.15
        region: {name: platform_toe_area, samples: 40, skip: 1}
    # half way along the bar, the torso passes under the roof rail: a pose of its own, with
    # the collision costs and the exact obstacle check of a phase, keeps it clear of the rail
    # (one straight move from standing inside to over the right foot grazed the rail, caught
    # the torso on it and let the body lurch right when it came free; see docs)
    nominal:
      - like: stand_up_inside
        base: {position: [0.12, -0.25, 1.10], rpy: [0.0, 0.3, 0.0]}   # half way, under the rail
    costs:
      orientation: {utorso: 100.0, pelvis: 100.0, l_foot: 5.0, r_foot: 5.0}   # square, not rolled
      collision: {weight: 1.0e4, margin: 0.05}
  - name: move_right_inside
    contacts:
      - {point: chest, surface: dash_bar.back}
      - {point: l_foot, surface: floor_pan.top, kind: planar, yaw: 0.0, at: [0.03, -0.25]}
      - point: r_foot
        kind: planar
        surface: platform.top
        anchor: r_foot_toe
        yaw: -0.15           # toes out a little, as the seated leg puts it; held to phase 4
        region: {name: platform_toe_area, samples: 40, skip: 1}
    # the paper also rests both arms on the bar here; on the emulator the hands then jam on
    # the dashboard and push the chest off the bar, so the arms stay free (see docs)
    nominal:
      - like: stand_up_inside
        base: {position: [0.25, -0.45, 1.12], rpy: [0.0, 0.3, 0.0]}   # over the right sole
    costs:
      orientation: {utorso: 100.0, pelvis: 100.0, l_foot: 5.0, r_foot: 5.0}   # square, not rolled
      contact_force: {l_foot: 1.0e-4}   # unload the left foot: it lifts next
      collision: {weight: 1.0e4, margin: 0.05}
  - name: left_foot_out
    contacts:
      - {point: chest, surface: dash_bar.back}
      # the left sole lands 15 cm left of the right toe's region (no overlap), fully on the
      # platform; the same `at` in stand_up keeps it there (a kept foot may not slide)
      - {point: l_foot, surface: platform.top, kind: planar, yaw: 0.0, at: [-0.03, 0.22]}
      - point: r_foot
        kind: planar
        surface: platform.top
        anchor: r_foot_toe
        yaw: -0.15           # toes out a little, as the seated leg puts it; held to phase 4
        region: {name: platform_toe_area, samples: 40, skip: 1}
    nominal:
      - like: move_right_inside
        base: {position: [0.15, -0.40, 1.15], rpy: [0.0, 0.3, 0.0]}
    costs:
      orientation: {utorso: 100.0, pelvis: 100.0, l_foot: 5.0, r_foot: 5.0}   # square, not rolled
      collision: {weight: 1.0e4, margin: 0.05}
  - name: lean_out            # ours: chest off the bar, still crouched under the roof rail
    # Standing, the roof rail (y -0.32, bottom z 1.88) is at shoulder height: the upper torso
    # has to be outboard of it while the centre of mass stays over feet only 20 cm apart.
    # Rolled out by the back (back_bkx) and the hips, the torso gets there with the load
    # shared between the feet; an upright torso gets there only with 97 % of the weight on
    # the outer foot, which tipped out of the door as the chest let go (docs, session 14).
    # The torso's inner top corners go outboard of the rail while still below it, so the
    # rise that follows passes beside the rail, not under it.
    contacts:
      - {point: l_foot, surface: platform.top, kind: planar, yaw: 0.0, at: [-0.03, 0.22],
         force_min: 180.0}     # per sole corner: each foot carries at least 42 % of the weight
      - point: r_foot
        kind: planar
        surface: platform.top
        anchor: r_foot_toe
        yaw: -0.15
        force_min: 180.0
        region: {name: platform_toe_area, samples: 40, skip: 1}
    nominal:
      - like: left_foot_out
        base: {position: [0.12, -0.45, 1.12], rpy: [0.0, 0.3, 0.0]}
        joints: {back_bkx: 0.4,
                 # forearms folded in front of the chest: arms hanging from a rolled torso
                 # swing the inner hand through the dashboard on the way
                 l_arm_shz: 0.0, l_arm_shx: -1.3, l_arm_ely: 2.5, l_arm_elx: 2.0,
                 r_arm_shz: 0.0, r_arm_shx: 1.3, r_arm_ely: 2.5, r_arm_elx: -2.0}
    costs:
      orientation: {pelvis: 10.0, l_foot: 5.0, r_foot: 5.0}   # the torso may roll
      keep_out:
        - {point: l_torso_top, axis: y, max: -0.40, weight: 1.0e4}        # outboard of the
        - {point: l_torso_back_top, axis: y, max: -0.40, weight: 1.0e4}   # rail (y -0.32)
        - {point: l_torso_back_top, axis: z, max: 1.82, weight: 1.0e4}    # and below it
      collision: {weight: 1.0e4, margin: 0.05}
  - name: stand_up
    contacts:
      - {point: l_foot, surface: platform.top, kind: planar, yaw: 0.0, at: [-0.03, 0.22],
         force_min: 180.0}
      - point: r_foot        # stays where it landed in phase 1: the feet are side by side
        kind: planar
        surface: platform.top
        anchor: r_foot_toe
        yaw: -0.15
        force_min: 180.0
        region: {name: platform_toe_area, samples: 40, skip: 1}
    nominal:
      - base: {position: [0.18, -0.45, 1.3]}
        joints: {l_leg_hpy: -0.3, r_leg_hpy: -0.3, l_leg_kny: 0.6, r_leg_kny: 0.6,
                 l_leg_aky: -0.3, r_leg_aky: -0.3,
                 back_bkx: 0.35,   # the torso rolled out beside the rail, the pelvis level
                 l_arm_shz: 0.0, l_arm_shx: -1.3, l_arm_ely: 2.5, l_arm_elx: 2.0,
                 r_arm_shz: 0.0, r_arm_shx: 1.3, r_arm_ely: 2.5, r_arm_elx: -2.0}
    costs:
      orientation: {pelvis: 10.0, l_foot: 5.0, r_foot: 5.0}   # the torso may roll
      collision: {weight: 1.0e4, margin: 0.05}
transitions:
  - from: sit
    to: right_foot_out
    motions:                                   # right foot out over the door sill
      - {swing: r_foot, clearance: 0.08, duration: 3.0, touchdown: soft}
      - {move: pose, duration: 2.0}
    # seated, the jig holds the hip where it slid to while the foot went out (5.7-5.8 cm from
    # the plan in two of eight randomized trials), and the pelvis cannot close that error until
    # the hip is released: the 5 cm default then never holds
    done_when: {force_above: {r_foot: 100.0}, tracking_error_below: 0.10}
  - from: right_foot_out
    to: lean_forward
    motions:                                   # wrists off, torso over the thighs
      - {release: r_wrist, retreat: 0.06, duration: 0.5}
      - {release: l_wrist, retreat: 0.06, duration: 0.5}
      - {move: pose, duration: 4.0}
    done_when: {tracking_error_below: 0.10}   # the hip still on the jig (see above)
  - from: lean_forward
    to: stand_up_inside
    shift: 5.0        # stand up: the planned support pose is balanced on the feet alone
    motions:
      - {release: pelvis_bottom, retreat: 0.03, duration: 0.5}
      - {move: pose, duration: 6.0}
    # standing inside, the body is over the left foot (the right one, outside, carries a
    # tenth of the weight until the body moves over it): the left foot carries it, the hip
    # is off the seat
    done_when: {force_above: {l_foot: 300.0}, tracking_error_below: 0.15}
  - from: stand_up_inside
    to: duck_under_rail
    motions:                                   # slide the chest right along the bar
      - {move: pose, duration: 5.0}   # two 5 s halves, slow: the body lags a fast sideways move
    done_when: {tracking_error_below: 0.15}
  - from: duck_under_rail
    to: move_right_inside
    motions:
      - {move: pose, duration: 5.0}
    done_when: {tracking_error_below: 0.15}
  - from: move_right_inside
    to: left_foot_out
    motions:
      - {swing: l_foot, clearance: 0.08, duration: 3.0, touchdown: soft}
      - {move: pose, duration: 2.0}
    done_when: {force_above: {l_foot: 100.0}, tracking_error_below: 0.15}
  - from: left_foot_out
    to: lean_out
    motions:                                   # chest off the bar, torso out under the rail
      - {release: chest, retreat: 0.05, duration: 1.5}
      - {move: pose, duration: 4.0}
    done_when: {force_above: {l_foot: 300.0, r_foot: 300.0}, tracking_error_below: 0.15}
  - from: lean_out
    to: stand_up
    motions:                                   # stand up on both feet beside the rail
      - {move: pose, duration: 5.0}
    done_when: {force_above: {l_foot: 300.0, r_foot: 300.0}}
controller:
  # the paper's heuristic takes the pelvis as the fixed point until the feet carry half the
  # weight; on our jig the hip slides ~3 cm forward while the right leg swings out, and that
  # error stays in the estimate for the rest of the run. A foot carrying a tenth of the weight
  # does not slide, so it is the better reference as soon as it carries that much. Its
  # centre of pressure, not its toe, is the fixed point: a lightly loaded foot pivots on its
  # heel, and its toe then moves.
  estimator: {reference_force_fraction: 0.1, foot_point: center_of_pressure}
  com_feedback: estimate
# the body lags a large move by up to ~15 cm; crouched over the bar, the plan itself tilts
# the pelvis by up to ~0.65 rad (moving right), so a fall is a tilt well beyond that
abort: {tracking_error_above: 0.25, tilt_above: 0.9}
# The pose optimizer this behaviour's execution was tuned and validated on (every candidate
# from its nominal pose, Gauss-Newton hinge rows, run to the step tolerance). The engine's
# defaults (warm starts, exact hinges, a cost-window stop) converge every candidate and plan
# in ~13 s instead of ~15 s with a lower total cost, but their sequences have not yet been
# executed successfully on the emulator: each falls in the move under the rail, like the
# randomized trials (docs/environment-polaris-ranger.md, "Session 18"). Delete these three
# lines to plan with the defaults.
planner: {warm_start: false, exact_hinges: false, cost_tolerance: 0.0}
success:
  final_contacts: {l_foot: platform.top, r_foot: platform.top}
  only_final_contacts: true
  pelvis_height_min: 0.8
view: {yaw: -20.0, pitch: -15.0, distance: 2.8}
