# colcon's defaults for a workspace holding this repository (colcon reads a
# colcon_defaults.yaml in the directory it runs in). colcon does not look inside
# a package's folder for more packages, and this repository's root is the
# hems_vibration package, so the interface package msg_defs/ (hems_vibration_msgs)
# must be named as a base path of its own. Copy this file to the workspace root:
#   cp src/hems_vibration/colcon_defaults.yaml . && colcon build
# The same file works in the repository itself (colcon build in the checkout).
# "." is colcon's default (every other package of the workspace is still found);
# "src/*/msg_defs" is this repository's msg_defs/ cloned under src/; "msg_defs"
# is it when colcon runs in the checkout. Patterns that match nothing are dropped.
build:
  base-paths: [".", "src/*/msg_defs", "msg_defs"]
test:
  base-paths: [".", "src/*/msg_defs", "msg_defs"]
list:
  base-paths: [".", "src/*/msg_defs", "msg_defs"]
graph:
  base-paths: [".", "src/*/msg_defs", "msg_defs"]
info:
  base-paths: [".", "src/*/msg_defs", "msg_defs"]
