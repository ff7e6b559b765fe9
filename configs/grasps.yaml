# Object parts and grasp strategies: data, not code (gen2real/demo/language.py reads it).
#
# A part is a box in the object frame (metres; the YCB mesh frame, z up as scanned) or
# `whole: true`; `outer_only: true` keeps only its outside (normals pointing away from its axis). A strategy names a part, an approach direction (the direction the hand
# moves in as it closes in, object frame), a grasp type, and the cue words and phrases of
# instructions that ask for it. Objects without an entry get strategies composed from the parts
# their geometry names (gen2real/demo/part_strategies.py: top, body, rim, cap, neck, handle, middle,
# end); `default` is what an object whose geometry names no graspable part gets.

grasp_types:
  power: {fingers: [thumb, index, middle, ring, little], cues: [power, firmly, wrap, whole hand, palm]}
  pinch: {fingers: [thumb, index, middle], cues: [pinch, fingertips, fingers, delicately, gently, precision]}
  lateral: {fingers: [thumb, index, middle], cues: [lateral, side of the finger, key grip]}
  hook: {fingers: [index, middle, ring, little], cues: [hook, hang, carry]}

# Words that ask for a grasp. An instruction needs one of them ("dance with the mug" asks for none);
# without a part cue it takes the object's default strategy. "move" and "push" are not in: an
# object can be moved without a grasp.
intent: [pick up, grasp, grab, lift, hold, grip, pick, take, squeeze, pinch, raise, seize, clutch, clasp,
         carry, get, fetch, bring, hoist, snatch, catch, wrap, hook]

default:
  parts:
    body: {whole: true}
  strategies:
    top_pinch: {part: body, approach: [0, 0, -1], grasp_type: pinch, default: true,
                cues: [top, above, from above, upper, pinch]}
    side_power: {part: body, approach: [0, -1, 0], grasp_type: power,
                 cues: [side, around, body, wrap, middle, whole]}

objects:
  025_mug:
    parts:
      handle: {box: {min: [0.020, -0.004, 0.010], max: [0.060, 0.040, 0.076]}}
      body: {box: {min: [-0.068, -0.030, 0.012], max: [0.015, 0.065, 0.062]}, outer_only: true}
    strategies:
      handle_pinch: {part: handle, approach: [-1, 0, 0], grasp_type: pinch,
                     cues: [handle, handles, loop, ear]}
      body_power: {part: body, approach: [0, -1, 0], grasp_type: power, default: true,
                   cues: [body, around, side, wrap, cylinder, outside, whole]}
  035_power_drill:
    parts:
      handle: {box: {min: [-0.075, -0.062, -0.01], max: [0.012, 0.045, 0.06]}}
      top: {box: {min: [-0.145, 0.045, -0.01], max: [0.050, 0.110, 0.06]}}
    strategies:
      handle_power: {part: handle, approach: [0, 0, -1], grasp_type: power, default: true,
                     cues: [handle, grip, trigger, pistol]}
      top_pinch: {part: top, approach: [0, 0, -1], grasp_type: pinch,
                  cues: [top, upper, head, motor, chuck, barrel, body]}
  005_tomato_soup_can:
    parts:
      body: {whole: true}
      top: {box: {min: [-0.045, 0.048, 0.06], max: [0.027, 0.120, 0.104]}}
    strategies:
      side_power: {part: body, approach: [0, -1, 0], grasp_type: power, default: true,
                   cues: [side, around, body, wrap, middle, whole]}
      top_pinch: {part: top, approach: [0, 0, -1], grasp_type: pinch,
                  cues: [top, above, lid, rim, upper]}
  021_bleach_cleanser:
    parts:
      body: {box: {min: [-0.075, -0.024, 0.05], max: [0.032, 0.048, 0.20]}}
      cap: {box: {min: [-0.075, -0.024, 0.20], max: [0.032, 0.048, 0.252]}}
    strategies:
      body_power: {part: body, approach: [1, 0, 0], grasp_type: power, default: true,
                   cues: [body, around, side, wrap, middle, whole]}
      cap_pinch: {part: cap, approach: [0, 0, -1], grasp_type: pinch,
                  cues: [cap, top, lid, neck, nozzle, spout, upper]}
  003_cracker_box:
    parts:
      body: {whole: true}
      top: {box: {min: [-0.051, -0.098, 0.15], max: [0.025, 0.070, 0.212]}}
    strategies:
      side_power: {part: body, approach: [0, -1, 0], grasp_type: power, default: true,
                   cues: [side, around, body, wrap, edge, whole]}
      top_pinch: {part: top, approach: [0, 0, -1], grasp_type: pinch,
                  cues: [top, above, upper, lid, flap]}
  011_banana:
    parts:
      body: {whole: true}
      middle: {box: {min: [-0.045, -0.040, -0.01], max: [0.068, 0.040, 0.04]}}
    strategies:
      middle_pinch: {part: middle, approach: [0, 0, -1], grasp_type: pinch, default: true,
                     cues: [middle, center, centre, top, above]}
      body_power: {part: body, approach: [0, 0, -1], grasp_type: power,
                   cues: [around, whole, body, wrap, firmly]}
