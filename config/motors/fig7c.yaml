name: fig7c
description: 'Fig. 7 (reconstruction): N = 4, banded with a flat top; inverse design
  (Eqs 39-43) through (f, U) = (3, 0), (5, 0.3), (7, 0.6), (10, 0)'
drag_ratio: 0.5
helices:
- chirality: -1
  pitch_angle: 0.785398
  turns: 5.55555616073106
  radius: 0.899999901961579
  wire_radius: 1.0
  magnetization: 1.771874806986937
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 16.24437738392155
  radius: 0.307798808278668
  wire_radius: 1.0
  magnetization: 0.3454066754613231
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 3.17366697427107
  radius: 1.5754646094045213
  wire_radius: 1.0
  magnetization: 12.668995967431472
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 13.599303093828627
  radius: 0.36766589916427433
  wire_radius: 1.0
  magnetization: 0.9856745801397991
  drag: 1.0
