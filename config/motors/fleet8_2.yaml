name: fleet8_2
description: inverse design (Eqs 39-43) through (f, U) = (0.85, 0), (1.147, 0.2125),
  (1.549, -0.087143)
drag_ratio: 0.5
helices:
- chirality: -1
  pitch_angle: 0.785398
  turns: 2.0134268920783014
  radius: 2.4833283093973657
  wire_radius: 1.0
  magnetization: 3.7858037673610245
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 1.3012912071757525
  radius: 3.8423374971169686
  wire_radius: 1.0
  magnetization: 12.22996827744978
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 3.6791509911643234
  radius: 1.359009187719603
  wire_radius: 1.0
  magnetization: 2.066174978645789
  drag: 1.0
