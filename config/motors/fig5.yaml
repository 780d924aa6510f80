name: fig5
description: 'Fig. 5: double-helical tug-of-war motor, f ~ (5.965, 8.480)'
drag_ratio: 0.5
helices:
- chirality: 1
  pitch_angle: 0.785398
  turns: 6.13
  radius: 1.0
  wire_radius: 1.0
  magnetization: 6.0
  drag: 1.0
- chirality: -1
  pitch_angle: 0.523599
  turns: 5.0
  radius: 1.0
  wire_radius: 1.0
  magnetization: 5.0
  drag: 1.0
