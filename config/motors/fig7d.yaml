name: fig7d
description: 'Fig. 7 (reconstruction): N = 4, forward then reverse band, zero velocity
  at the last point; inverse design (Eqs 39-43) through (f, U) = (3, 0), (5, 0.5),
  (7, -0.5), (9, 0)'
drag_ratio: 0.5
helices:
- chirality: -1
  pitch_angle: 0.785398
  turns: 3.3333336964386358
  radius: 1.4999998366026317
  wire_radius: 1.0
  magnetization: 4.921874463852604
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 1.5816597316529568
  radius: 3.16123620013681
  wire_radius: 1.0
  magnetization: 36.434326985198254
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 2.588095328449928
  radius: 1.9319226556444578
  wire_radius: 1.0
  magnetization: 19.05041168167397
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 18.471567071312837
  radius: 0.27068629211027917
  wire_radius: 1.0
  magnetization: 0.48084144096153836
  drag: 1.0
