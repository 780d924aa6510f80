name: fleet8_8
description: inverse design (Eqs 39-43) through (f, U) = (6.1, 0), (8.235, 0.5), (11.117,
  -0.205367)
drag_ratio: 0.5
helices:
- chirality: -1
  pitch_angle: 0.785398
  turns: 6.146888369480478
  radius: 0.813419684799415
  wire_radius: 1.0
  magnetization: 2.9149431275850963
  drag: 1.0
- chirality: 1
  pitch_angle: 0.785398
  turns: 3.968932546657113
  radius: 1.2597845746235514
  wire_radius: 1.0
  magnetization: 9.4390235733057
  drag: 1.0
- chirality: -1
  pitch_angle: 0.785398
  turns: 11.201597872023385
  radius: 0.4463648898241365
  wire_radius: 1.0
  magnetization: 1.599700031052191
  drag: 1.0
