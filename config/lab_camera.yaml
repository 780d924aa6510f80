# The default lab (config/lab.yaml) seen through a microscope camera: swimmers/poses are its frames
# (30 fps, 0.2 um tracking noise per axis, 50 ms latency), swimmers/true_poses the truth.
#   tugwar lab --lab config/lab_camera.yaml      (see docs/camera.md)
description: three tail-free tug-of-war motors, bands 1-2.4 Hz, 2.8-5 Hz, 5.6-9.5 Hz at 5 mT
length_scale: 1.0e-6              # R, m: nondimensional length -> metres
characteristic_frequency: 6.2832  # Omega, rad/s, at reference_field: f = 2 pi F / Omega (here f = F in Hz)
reference_field: 0.005            # T; Omega is linear in the field amplitude (Eq 15)
rotation_axis: [0.0, 0.0, 1.0]    # the field turns about z; the motors swim along z
seed: 7                           # fabrication error, thermal noise and the camera's noise
camera: {frame_rate: 30.0, position_noise: 2.0e-7, latency: 0.05}  # Hz, m (std per axis), s
fleet:
  - {name: low,  motor: motors/lab_low.yaml,  position: [-2.0e-5, 0.0, 0.0], goal: [-2.0e-5, 0.0, 3.0e-5], fabrication_error: 0.02}
  - {name: mid,  motor: motors/lab_mid.yaml,  position: [0.0, 0.0, 0.0],     goal: [0.0, 0.0, -2.5e-5],    fabrication_error: 0.02}
  - {name: high, motor: motors/lab_high.yaml, position: [2.0e-5, 0.0, 0.0],  goal: [2.0e-5, 0.0, 2.0e-5],  fabrication_error: 0.02}
