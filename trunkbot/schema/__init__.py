"""One schema for every file a user gives trunkbot (pydantic v2 models).

Each file kind has a model here — trunk config (`trunk.TrunkFile`), calibration
(`calibration.CalibrationFile`), foods and scenes (`foods.FoodsFile`, `foods.SceneFile`),
keyframes (`keyframes.KeyframesFile`), and line 2 of a motion file (`motion.MotionMetaLine`).
A model checks types, shapes, physically plausible ranges, unknown keys and duplicates; the
loaders (`trunkbot.config`, `trunkbot.hardware.calibration`, `trunkbot.behaviors.foods`,
`trunkbot.motion.keyframes`, `trunkbot.motion.motion_file`) validate with it and then build
their own dataclasses, so nothing else depends on pydantic. `validate` turns the first problem
into one `ConfigError` line: ``my-trunk.yaml: servos[7].id: 7 is used twice``.
docs/files.md is generated from these models (``python -m trunkbot.schema.docs``).
"""

from trunkbot.schema._base import At, validate

__all__ = ["At", "validate"]
