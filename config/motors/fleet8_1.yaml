name: fleet8_1
description: inverse design (Eqs 39-43) through (f, U) = (0.6, 0), (0.81, 0.15), (1.094,
  -0.061534)
drag_ratio: 0.5
helices:
- chirality: -1
  pitch_angle: 0.785398
  turns: 2.015373235895239
  radius: 2.4809300386382147
  wire_radius: 1.0
  magnetization: 2.6671729617403614
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 1.302270134876445
  radius: 3.839449178855955
  wire_radius: 1.0
  magnetization: 8.623702387649244
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 3.6804781412197194
  radius: 1.3585191402177403
  wire_radius: 1.0
  magnetization: 1.4582088835780789
  drag: 1.0
