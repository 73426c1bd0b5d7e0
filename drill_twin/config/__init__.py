"""Frozen, validated configuration dataclasses (:mod:`.types`) and the YAML loaders that feed them (:mod:`.files`).

The same files feed the ROS nodes (``--params-file``) and the CLIs (``--config``):
:func:`load_params` flattens a ROS 2 params file (``/**: ros__parameters: ...``) or a
plain mapping into dotted keys, and :func:`twin_config` turns such a flat dict into
:class:`TwinConfig`. Units are SI unless the field name says otherwise.
"""

from __future__ import annotations

from .files import (MAX_CONFIG_BYTES, check_params, config_dir, load_params, load_stochastic, load_string_config,
                    load_twin_config, ros_params_document, twin_config)
from .types import (LAWS, TABLE3, TABLE4, BitRockParams, ControllerConfig, Section, StochasticParams, StringConfig,
                    TwinConfig)

__all__ = [
    "LAWS",
    "Section",
    "StringConfig",
    "BitRockParams",
    "StochasticParams",
    "ControllerConfig",
    "TwinConfig",
    "TABLE3",
    "TABLE4",
    "config_dir",
    "load_params",
    "check_params",
    "ros_params_document",
    "load_string_config",
    "load_stochastic",
    "twin_config",
    "load_twin_config",
    "MAX_CONFIG_BYTES",
]
