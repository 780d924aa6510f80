name: fig7a
description: 'Fig. 7 (reconstruction): N = 3, banded with a zero-velocity last transition
  point (better drop-off than Fig. 5); inverse design (Eqs 39-43) through (f, U) =
  (4, 0), (6, 0.5), (9, 0)'
drag_ratio: 0.5
helices:
- chirality: -1
  pitch_angle: 0.785398
  turns: 4.969040491284959
  radius: 1.0062304802646185
  wire_radius: 1.0
  magnetization: 2.924999681375264
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 4.134491603350313
  radius: 1.2093385305096125
  wire_radius: 1.0
  magnetization: 6.337499309646404
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 24.61743881627968
  radius: 0.20310805024499404
  wire_radius: 1.0
  magnetization: 0.2681437496924338
  drag: 1.0
