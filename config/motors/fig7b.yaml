name: fig7b
description: 'Fig. 7 (reconstruction): N = 3, reversing band; inverse design (Eqs
  39-43) through (f, U) = (3, 0), (5, -0.4), (8, 0.6)'
drag_ratio: 0.5
helices:
- chirality: 1
  pitch_angle: 0.785398
  turns: 5.555556160731059
  radius: 0.8999999019615791
  wire_radius: 1.0
  magnetization: 1.7549998088251586
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 2.586011017735472
  radius: 1.933479774722081
  wire_radius: 1.0
  magnetization: 13.499577167856295
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 4.838023585930732
  radius: 1.033479872760502
  wire_radius: 1.0
  magnetization: 6.171133301659937
  drag: 1.0
