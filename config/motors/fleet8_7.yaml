name: fleet8_7
description: inverse design (Eqs 39-43) through (f, U) = (4.5, 0), (6.075, 0.5), (8.201,
  -0.205372)
drag_ratio: 0.5
helices:
- chirality: -1
  pitch_angle: 0.785398
  turns: 4.534589780764288
  radius: 1.1026355727280954
  wire_radius: 1.0
  magnetization: 3.9513673507264615
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 2.927862092970396
  radius: 1.7077307063077427
  wire_radius: 1.0
  magnetization: 12.795461418936469
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 8.263163463934655
  radius: 0.6050951335796472
  wire_radius: 1.0
  magnetization: 2.1686278299124657
  drag: 1.0
