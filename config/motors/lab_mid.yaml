name: lab_mid
description: 'inverse design (Eqs 39-43) through (f, U) = (2.8, 0), (3.8, 0.6), (5,
  -0.265817); U_3 chosen so that sum_j A_j f_j^2 = 0 (no 1/f tail above f_3), made with: tugwar design
  --frequencies 2.8,3.8,5.0 --velocities 0,0.6,-0.265817 --pitch-angle 0.785398
  --name lab_mid (docs/lab.md, The lab file)'
drag_ratio: 0.5
helices:
- chirality: -1
  pitch_angle: 0.785398
  turns: 2.378747032947546
  radius: 2.10194692026769
  wire_radius: 1.0
  magnetization: 8.934544481291711
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 1.463844752501973
  radius: 3.4156627548475367
  wire_radius: 1.0
  magnetization: 32.018756349506326
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 3.805998122568952
  radius: 1.3137158345798465
  wire_radius: 1.0
  magnetization: 6.232234240647313
  drag: 1.0
