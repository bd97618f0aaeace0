"""One convention for every node's parameters: a table of name → Param (no rclpy).

Each node package keeps its table beside its pure configuration code (the controller's
``params.PARAMS``, the simulator's ``parameters.PARAMS``, the driver's ``node.PARAMETERS``); the node
declares exactly the table, its YAML is tested against the table's defaults, and the parameter
tables of the READMEs are checked against it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Param:
    """One declared parameter: default (its type is the parameter's type) and description."""

    default: Any
    description: str
    runtime: bool = True  # may change while the node runs (else start-up only, or only in a safe state)


def defaults(table: Mapping[str, Param]) -> dict[str, Any]:
    """Parameter name -> default value."""
    return {name: param.default for name, param in table.items()}
