name: fig7i
description: 'Fig. 7 (reconstruction): N = 5, forward and reverse bands with a prescribed
  crossover f = 6; inverse design (Eqs 39-43) through (f, U) = (3, 0), (5, 0.6), (6,
  0), (8, -0.6), (10, 0)'
drag_ratio: 0.5
helices:
- chirality: -1
  pitch_angle: 0.785398
  turns: 2.2222224642924235
  radius: 2.2499997549039477
  wire_radius: 1.0
  magnetization: 11.137498786775026
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 1.4184106845191051
  radius: 3.5250721491111645
  wire_radius: 1.0
  magnetization: 45.56249503680693
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 7.20446879075505
  radius: 0.6940136941693913
  wire_radius: 1.0
  magnetization: 2.119282264713295
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 2.0524749184686026
  radius: 2.4360833620956557
  wire_radius: 1.0
  magnetization: 34.81574972206785
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 10.706700619858594
  radius: 0.46699727371904753
  wire_radius: 1.0
  magnetization: 1.5993008343952702
  drag: 1.0
