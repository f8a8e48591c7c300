"""The reference UAV-Track VLA: configuration, torch model, training and ONNX export.

``import uavtrack.model`` needs no torch; its torch modules (``modeling``, ``vision``,
``text``, ``training``, ``export``...) are imported only where used, and need
``pip install 'uavtrack[train]'``. docs/MODEL.md describes the architecture as built.
"""

from __future__ import annotations

from .configuration import Config, ConfigError, ExportConfig, ModelConfig, TrainConfig, load_config

__all__ = ["Config", "ConfigError", "ExportConfig", "ModelConfig", "TrainConfig", "load_config"]
