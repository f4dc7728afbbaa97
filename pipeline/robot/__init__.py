"""Device kinematics: models as data (protocols/devices/*.toml), vectorised FK, Jacobians,
manipulability, workspace and ROM-coverage analyses."""
