name: fleet8_1
description: inverse design (Eqs 39-43) through (f, U) = (0.6, 0), (0.81, 0.5), (1.094,
  -0.205115)
drag_ratio: 0.5
helices:
- chirality: -1
  pitch_angle: 0.785398
  turns: 0.6046119707685719
  radius: 8.269766795460715
  wire_radius: 1.0
  magnetization: 29.635255130448456
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 0.3906804177719969
  radius: 12.798184328035672
  wire_radius: 1.0
  magnetization: 95.81922086295442
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 1.1041384686886173
  radius: 4.528417532574957
  wire_radius: 1.0
  magnetization: 16.202466898194555
  drag: 1.0
