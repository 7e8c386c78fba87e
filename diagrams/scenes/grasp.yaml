# contact.SCENES['grasp']() as YAML: load with config_io.load_config(ContactScene, ...)
obstacles:
- name: object
  shape: cylinder
  size: [0.1114, 0.3]
  mesh: ''
  position: [0.1611, 0.0, 0.2385]
  rpy: [1.5707963267948966, 0.0, 0.0]
  friction: 0.8
  movable: true
params:
  stiffness: 2000.0
  dissipation: 5.0
  damping: 0.0
  friction_velocity: 0.005
  max_force: 100.0
  self_contact: false
  self_friction: 0.3
  max_contacts: 32
