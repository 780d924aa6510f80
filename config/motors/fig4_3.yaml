name: fig4_3
description: Fig. 4, (n1, n2, n3) = (2, 6, 1)
drag_ratio: 0.5
helices:
- chirality: 1
  pitch_angle: 0.785398
  turns: 2.0
  radius: 1.0
  wire_radius: 1.0
  magnetization: 6.0
  drag: 1.0
- chirality: -1
  pitch_angle: 0.523599
  turns: 6.0
  radius: 1.0
  wire_radius: 1.0
  magnetization: 5.0
  drag: 1.0
- chirality: 1
  pitch_angle: 0.628319
  turns: 1.0
  radius: 1.0
  wire_radius: 1.0
  magnetization: 3.0
  drag: 1.0
