# contact.SCENES['corridor']() as YAML: load with config_io.load_config(ContactScene, ...)
obstacles:
- name: wall_left
  shape: box
  size: [0.05, 0.4, 0.6]
  mesh: ''
  position: [-0.08499999999999999, 0.0, 0.3]
  rpy: [0.0, 0.0, 0.0]
  friction: 0.5
  movable: false
- name: wall_right
  shape: box
  size: [0.05, 0.4, 0.6]
  mesh: ''
  position: [0.08499999999999999, 0.0, 0.3]
  rpy: [0.0, 0.0, 0.0]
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
