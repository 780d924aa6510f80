name: fig7j
description: 'Fig. 7 (reconstruction): N = 6, separated forward and reverse bands;
  inverse design (Eqs 39-43) through (f, U) = (3, 0), (5, 0.5), (6, 0), (8, 0), (10,
  -0.5), (12, 0)'
drag_ratio: 0.5
helices:
- chirality: -1
  pitch_angle: 0.785398
  turns: 2.2222224642924235
  radius: 2.2499997549039477
  wire_radius: 1.0
  magnetization: 11.179686282179475
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 1.4184106845191051
  radius: 3.5250721491111645
  wire_radius: 1.0
  magnetization: 45.73508024527966
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 4.96610016324538
  radius: 1.0068262490969304
  wire_radius: 1.0
  magnetization: 4.4771714944673455
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 3.7545907413037356
  radius: 1.3317030655287376
  wire_radius: 1.0
  magnetization: 10.443551348871633
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 2.410472403435665
  radius: 2.0742821999843106
  wire_radius: 1.0
  magnetization: 31.67226347706977
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 10.541117974740514
  radius: 0.4743329893452865
  wire_radius: 1.0
  magnetization: 1.9874276487279663
  drag: 1.0
