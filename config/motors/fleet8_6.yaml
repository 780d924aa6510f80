name: fleet8_6
description: inverse design (Eqs 39-43) through (f, U) = (3.3, 0), (4.455, 0.5), (6.014,
  -0.205377)
drag_ratio: 0.5
helices:
- chirality: -1
  pitch_angle: 0.785398
  turns: 3.3253658392271452
  radius: 1.503593962811039
  wire_radius: 1.0
  magnetization: 5.388228205536083
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 2.147063219608616
  radius: 2.3287623551724947
  wire_radius: 1.0
  magnetization: 17.448935889590466
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 6.059369270908533
  radius: 0.8251683923614557
  wire_radius: 1.0
  magnetization: 2.957464135054332
  drag: 1.0
