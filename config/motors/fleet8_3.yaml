name: fleet8_3
description: inverse design (Eqs 39-43) through (f, U) = (1.2, 0), (1.62, 0.5), (2.187,
  -0.205355)
drag_ratio: 0.5
helices:
- chirality: -1
  pitch_angle: 0.785398
  turns: 1.2092239415371437
  radius: 4.134883397730357
  wire_radius: 1.0
  magnetization: 14.817627565224228
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 0.7808012986722633
  radius: 6.4036778736182915
  wire_radius: 1.0
  magnetization: 47.978300887964366
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 2.2038135464179307
  radius: 2.2687944758879346
  wire_radius: 1.0
  magnetization: 8.130364002101825
  drag: 1.0
