name: fleet8_4
description: inverse design (Eqs 39-43) through (f, U) = (1.7, 0), (2.295, 0.5), (3.098,
  -0.205398)
drag_ratio: 0.5
helices:
- chirality: -1
  pitch_angle: 0.785398
  turns: 1.7130672505109532
  radius: 2.918741221927312
  wire_radius: 1.0
  magnetization: 10.45950181074652
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 1.1059945028147158
  radius: 4.520818129995386
  wire_radius: 1.0
  magnetization: 33.87565149578016
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 3.1209487976638046
  radius: 1.6020769080680737
  wire_radius: 1.0
  magnetization: 5.742738347204946
  drag: 1.0
