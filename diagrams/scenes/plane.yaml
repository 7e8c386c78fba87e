# contact.SCENES['plane']() as YAML: load with config_io.load_config(ContactScene, ...)
obstacles:
- name: plane
  shape: box
  size: [2.0, 2.0, 2.0]
  mesh: ''
  position: [1.055, 0.0, 0.0]
  rpy: [0.0, 0.0, 0.0]
  friction: 0.0
  movable: false
params:
  stiffness: 3000.0
  dissipation: 0.0
  damping: 30.0
  friction_velocity: 0.005
  max_force: 100.0
  self_contact: false
  self_friction: 0.3
  max_contacts: 32
