"""Stage 2: metric depth for a video (emulated network or a real one), scale-aligned."""

DEPTH_STAGE_VERSION = "2"  # 2: the per-frame alignment is motion-aware
