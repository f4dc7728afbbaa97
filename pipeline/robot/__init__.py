"""Device kinematics: models as data (pipeline/robot/devices/, pipeline/kinds/*/protocols/devices/), vectorised FK, Jacobians,
manipulability, workspace and ROM-coverage analyses."""
