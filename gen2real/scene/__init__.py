"""Stage 0: the object resting on a table and the first RGB-D frame."""

from gen2real.scene.stage import SCENE_STAGE_VERSION, SceneResult, make_scene

__all__ = ["SCENE_STAGE_VERSION", "SceneResult", "make_scene"]
