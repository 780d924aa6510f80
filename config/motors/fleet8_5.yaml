name: fleet8_5
description: inverse design (Eqs 39-43) through (f, U) = (2.4, 0), (3.24, 0.5), (4.374,
  -0.205355)
drag_ratio: 0.5
helices:
- chirality: -1
  pitch_angle: 0.785398
  turns: 2.4184478830742875
  radius: 2.0674416988651787
  wire_radius: 1.0
  magnetization: 7.408813782612114
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 1.5616025973445267
  radius: 3.2018389368091458
  wire_radius: 1.0
  magnetization: 23.989150443982183
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 4.407627092835861
  radius: 1.1343972379439673
  wire_radius: 1.0
  magnetization: 4.065182001050912
  drag: 1.0
