name: lab_low
description: 'inverse design (Eqs 39-43) through (f, U) = (1, 0), (1.6, 0.5), (2.4,
  -0.191825); U_3 chosen so that sum_j A_j f_j^2 = 0 (no 1/f tail above f_3), made with: tugwar design
  --frequencies 1.0,1.6,2.4 --velocities 0,0.5,-0.191825 --pitch-angle 0.785398
  --name lab_low (docs/lab.md, The lab file)'
drag_ratio: 0.5
helices:
- chirality: -1
  pitch_angle: 0.785398
  turns: 1.3877774841502146
  radius: 3.6028830681466757
  wire_radius: 1.0
  magnetization: 9.374998978766868
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 0.9329595739292714
  radius: 5.359289019289334
  wire_radius: 1.0
  magnetization: 33.189845775386296
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 2.8467223062795752
  radius: 1.7564059511426586
  wire_radius: 1.0
  magnetization: 5.347267815516102
  drag: 1.0
