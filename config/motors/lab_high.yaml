name: lab_high
description: 'inverse design (Eqs 39-43) through (f, U) = (5.6, 0), (7.2, 0.8), (9.5,
  -0.323168); U_3 chosen so that sum_j A_j f_j^2 = 0 (no 1/f tail above f_3), made with: tugwar design
  --frequencies 5.6,7.2,9.5 --velocities 0,0.8,-0.323168 --pitch-angle 0.785398
  --name lab_high (docs/lab.md, The lab file)'
drag_ratio: 0.5
helices:
- chirality: -1
  pitch_angle: 0.785398
  turns: 3.142697147612507
  radius: 1.590990084360651
  wire_radius: 1.0
  magnetization: 10.237498884813423
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 2.0497705910924005
  radius: 2.4392973641676217
  wire_radius: 1.0
  magnetization: 30.940895850784592
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 5.894090642647475
  radius: 0.8483072798069708
  wire_radius: 1.0
  magnetization: 4.937429274521497
  drag: 1.0
