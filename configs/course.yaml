# A short obstacle course: the paper's bump, a sharp step of the wheel radius and a stretch of
# ISO 8608 class D rough ground. At speed the wheel-centre path is rounded within 2 cm at sharp
# corners (about a soft tyre's give): with 1 mm, meeting the step at 0.2 m/s is an impact.
name: course
smoothing: 0.02
features:
  - {type: bump, height: 0.225, width: 0.225, centre: 0.0}
  - {type: step, height: 0.10, at: 1.6}
  - {type: rough, from: 3.0, to: 4.2, class: D, seed: 1}
