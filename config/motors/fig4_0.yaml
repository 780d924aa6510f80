name: fig4_0
description: Fig. 4, (n1, n2, n3) = (8, 0, 0) (n = 0 helices left out)
drag_ratio: 0.5
helices:
- chirality: 1
  pitch_angle: 0.785398
  turns: 8.0
  radius: 1.0
  wire_radius: 1.0
  magnetization: 6.0
  drag: 1.0
