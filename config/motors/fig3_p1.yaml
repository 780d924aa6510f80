name: fig3_p1
description: 'Fig. 3, (n1, n2) = (1 - p/4, p/4), p = 1: intermediate stage'
drag_ratio: 0.5
helices:
- chirality: 1
  pitch_angle: 0.785398
  turns: 0.75
  radius: 1.0
  wire_radius: 1.0
  magnetization: 6.0
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 0.25
  radius: 1.0
  wire_radius: 1.0
  magnetization: 3.0
  drag: 1.0
