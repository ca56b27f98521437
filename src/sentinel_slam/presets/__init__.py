"""Robot presets: ready parameter files for common LiDAR / depth-camera stacks.

Each preset is a partial ROS 2 parameter file shipped with the package (``<name>.yaml`` here):
the deployment profile plus the stack's topic names, frames and range limits, with comments
saying which driver file each value comes from. Its first line is ``# <name>: <what it is for>``.
"""

from __future__ import annotations

from importlib import resources

from ..errors import ParameterError
from ..params import Params, dump_params, params_from_yaml

__all__ = ["PRESETS", "describe_presets", "load_preset", "preset_header", "preset_path",
           "preset_text", "render_preset"]


def _names() -> tuple[str, ...]:
    root = resources.files(__name__)
    return tuple(sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".yaml")))


PRESETS: tuple[str, ...] = _names()


def _check(name: str) -> str:
    if name not in PRESETS:
        raise ParameterError(f"unknown preset '{name}' (known: {', '.join(PRESETS)}; "
                             "sentinel params --presets lists them)")
    return name


def preset_text(name: str) -> str:
    """The preset file's text as shipped."""
    return resources.files(__name__).joinpath(f"{_check(name)}.yaml").read_text(encoding="utf-8")


def preset_path(name: str) -> str:
    """A file system path of the preset (for a ROS 2 launch's ``parameters=[...]``)."""
    return str(resources.files(__name__).joinpath(f"{_check(name)}.yaml"))


def preset_header(name: str) -> list[str]:
    """The preset's leading comment lines (its description and sources), without ``# ``."""
    out = []
    for line in preset_text(name).splitlines():
        if not line.startswith("#"):
            break
        out.append(line[1:].removeprefix(" "))
    return out


def describe_presets() -> list[tuple[str, str]]:
    """(name, what it is for) per preset, from each file's first line."""
    rows = []
    for name in PRESETS:
        first = preset_header(name)[0] if preset_header(name) else ""
        rows.append((name, first.split(":", 1)[1].strip() if ":" in first else first))
    return rows


def load_preset(name: str) -> Params:
    """The validated parameters of preset `name`."""
    return params_from_yaml(preset_text(name), origin=f"preset {name}")


def render_preset(name: str) -> str:
    """A complete parameter file for the preset: its source comments, then every parameter."""
    head = "".join(f"# {line}".rstrip() + "\n" for line in preset_header(name))
    return head + "#\n" + dump_params(load_preset(name))
