"""The networks: the report's pose models (pose_ae) and the sequence in-betweener (inbetween)."""
from .pose_ae import MODELS, PoseAE, PoseVAE, build_model, count_parameters

__all__ = ["MODELS", "PoseAE", "PoseVAE", "build_model", "count_parameters"]
