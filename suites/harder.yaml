# Both suites of avoid as one leaderboard: the families of suites/standard.yaml (obstacles unlike
# training's) and of suites/realism.yaml (a harder simulator), each with its own seeds. Used to
# choose levers on both at once (ablations/realism.yaml scores each lever's final network on its
# validation split); report with the two suites themselves.
# Format avoid.suite v1 (avoidcli/stages/suite_file.py, docs/formats.md).
format: avoid.suite
version: 1
name: harder
description: >-
  Every family of the standard and the realism suites: unlike obstacles, denser and sparser
  corridors, the paper's maps, and a camera, drone and obstacles that are not perfect.
max_attempts: 50
include: [standard.yaml, realism.yaml]
