name: fleet8_4
description: inverse design (Eqs 39-43) through (f, U) = (1.7, 0), (2.295, 0.425),
  (3.098, -0.174588)
drag_ratio: 0.5
helices:
- chirality: -1
  pitch_angle: 0.785398
  turns: 2.015373235895239
  radius: 2.4809300386382147
  wire_radius: 1.0
  magnetization: 7.556990058264358
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 1.3011704426395094
  radius: 3.8426941130457686
  wire_radius: 1.0
  magnetization: 24.47514167808561
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 3.6717079661359775
  radius: 1.3617640744075534
  wire_radius: 1.0
  magnetization: 4.149120549522301
  drag: 1.0
