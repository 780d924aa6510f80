name: fig8
description: 'Fig. 8: the design of the fabrication-error experiment (values to one
  decimal place)'
drag_ratio: 0.5
helices:
- chirality: 1
  pitch_angle: 0.785398
  turns: 4.0
  radius: 1.0
  wire_radius: 1.0
  magnetization: 18.0
  drag: 1.0
- chirality: -1
  pitch_angle: 0.523599
  turns: 9.3
  radius: 1.0
  wire_radius: 1.0
  magnetization: 9.0
  drag: 1.0
- chirality: 1
  pitch_angle: 0.628319
  turns: 6.5
  radius: 1.0
  wire_radius: 1.0
  magnetization: 4.1
  drag: 1.0
