name: fleet8_3
description: inverse design (Eqs 39-43) through (f, U) = (1.2, 0), (1.62, 0.3), (2.187,
  -0.123213)
drag_ratio: 0.5
helices:
- chirality: -1
  pitch_angle: 0.785398
  turns: 2.015373235895239
  radius: 2.4809300386382147
  wire_radius: 1.0
  magnetization: 5.334345923480723
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 1.3013354977871054
  radius: 3.842206724170975
  wire_radius: 1.0
  magnetization: 17.272188319667176
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 3.673022577363219
  radius: 1.3612766855327605
  wire_radius: 1.0
  magnetization: 2.9269310407566556
  drag: 1.0
