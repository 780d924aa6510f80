name: fleet8_2
description: inverse design (Eqs 39-43) through (f, U) = (0.85, 0), (1.147, 0.5),
  (1.549, -0.205043)
drag_ratio: 0.5
helices:
- chirality: -1
  pitch_angle: 0.785398
  turns: 0.8557064291332781
  radius: 5.843125433876154
  wire_radius: 1.0
  magnetization: 20.959467224144074
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 0.5530484208577099
  radius: 9.04079970474487
  wire_radius: 1.0
  magnetization: 67.70925072245126
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 1.5636364358780186
  radius: 3.1976742708687156
  wire_radius: 1.0
  magnetization: 11.439071045701493
  drag: 1.0
