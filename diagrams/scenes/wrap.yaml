# contact.SCENES['wrap']() as YAML: load with config_io.load_config(ContactScene, ...)
obstacles:
- name: cylinder
  shape: cylinder
  size: [0.03, 0.4]
  mesh: ''
  position: [0.09, 0.0, 0.25]
  rpy: [1.5707963267948966, 0.0, 0.0]
  friction: 0.5
  movable: false
params:
  stiffness: 2000.0
  dissipation: 5.0
  damping: 0.0
  friction_velocity: 0.005
  max_force: 100.0
  self_contact: true
  self_friction: 0.3
  max_contacts: 32
