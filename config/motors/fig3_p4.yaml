name: fig3_p4
description: 'Fig. 3, (n1, n2) = (1 - p/4, p/4), p = 4: single left-handed helix (bottom
  dashed line)'
drag_ratio: 0.5
helices:
- chirality: -1
  pitch_angle: 0.785398
  turns: 1.0
  radius: 1.0
  wire_radius: 1.0
  magnetization: 3.0
  drag: 1.0
