"""The parameter options every scoring command shares: ``--profile``, ``--params``, ``--preset``.

One place decides how a command gets its parameters, so ``sentinel score``, ``live``, ``batch``,
``report``, ``calibrate``, ``experiment`` and ``evaluate`` all read them the same way:

- ``--profile NAME``: a built-in profile (``deployment``, the shipping default, or ``paper``);
- ``--params FILE``: a parameter file, which names its own profile;
- ``--preset NAME``: a robot preset (a deployment-profile file with a stack's topics and frames).

The three are mutually exclusive. A profile or preset name given where a file is expected
(``--params deployment`` with no such file) is answered with the option that was meant.

``-p KEY:=VALUE`` (repeatable, ROS 2 style) then overrides one key: KEY dotted as in the file
(``topics.scan``, ``gate.mode``), VALUE read as YAML (``/base_scan``, ``0.7``, ``true``,
``[0, 0, 0.1]``; nothing after ``:=`` is the empty string), validated like the file.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from ..errors import ParameterError
from ..params import DEFAULT_PROFILE, PROFILES, Params, get_profile, load_params

__all__ = ["add_override_option", "add_params_options", "apply_overrides", "params_from_args",
           "parse_override", "resolve_params"]

_DEFAULT_ATTR = "_default_profile"


def add_params_options(
    parser: argparse.ArgumentParser,
    *,
    default_profile: str = DEFAULT_PROFILE,
    why_default: str = "",
    presets: bool = False,
) -> None:
    """Add the mutually exclusive ``--profile`` / ``--params`` (/ ``--preset``) options.

    Args:
        parser: the subcommand's parser.
        default_profile: the profile used when none of the options is given.
        why_default: a short reason shown in ``--help`` when the default is not the shipping one.
        presets: also offer ``--preset NAME`` (commands that run on a robot's recordings).
    """
    names = ", ".join(sorted(PROFILES))
    reason = f": {why_default}" if why_default else ""
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--profile", metavar="NAME", default=None,
        help=f"parameter profile ({names}; default {default_profile}{reason})",
    )
    group.add_argument(
        "--params", metavar="FILE", default=None,
        help="parameter file (sentinel params --dump); the file names its own profile",
    )
    if presets:
        group.add_argument(
            "--preset", metavar="NAME", default=None,
            help="robot preset: the deployment profile with a sensor stack's topics, frames and "
                 "range limits (list them with sentinel params --presets)",
        )
    parser.set_defaults(**{_DEFAULT_ATTR: default_profile})
    add_override_option(parser)


def add_override_option(parser: argparse.ArgumentParser) -> None:
    """Add ``-p KEY:=VALUE`` (repeatable) to a command that takes parameters."""
    parser.add_argument(
        "-p", "--param", dest="overrides", metavar="KEY:=VALUE", action="append", default=[],
        help="override one parameter, applied after the profile, file or preset and validated "
             "like them (repeatable; KEY dotted as in the file, VALUE as YAML), e.g. "
             "-p topics.scan:=/base_scan -p gate.mode:=mask",
    )


def parse_override(text: str) -> tuple[str, Any]:
    """``KEY:=VALUE`` -> (KEY, VALUE parsed as YAML; empty -> "").

    Raises:
        ParameterError: no ``:=``, an empty key, or a value that is not YAML.
    """
    key, sep, raw = text.partition(":=")
    key = key.strip()
    if not sep or not key:
        raise ParameterError(f"-p {text}: expected KEY:=VALUE, e.g. -p topics.scan:=/base_scan")
    if key == "profile":
        raise ParameterError(f"-p {text}: choose the profile with --profile")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        raise ParameterError(f"-p {text}: the value is not valid YAML") from None
    return key, value


def apply_overrides(params: Params, overrides: Sequence[str]) -> Params:
    """`params` with every ``KEY:=VALUE`` of `overrides` applied in order, validated
    together (a cross-key rule sees them all)."""
    values: dict[str, Any] = {}
    for text in overrides:
        key, value = parse_override(text)
        values[key] = value
    if not values:
        return params
    try:
        return params.with_values(values)
    except ParameterError as exc:
        given = " ".join(f"-p {t}" for t in overrides)
        raise ParameterError(f"{given}: {exc}") from None


def resolve_params(
    profile: str | None = None,
    params_file: str | None = None,
    preset: str | None = None,
    *,
    default_profile: str = DEFAULT_PROFILE,
) -> Params:
    """The parameters named by at most one of `profile`, `params_file` and `preset`.

    Raises:
        ParameterError: more than one given, an unknown profile or preset, or a file that does
            not exist or does not validate (a profile or preset name where a file was expected
            says which option was meant).
    """
    from ..presets import PRESETS, load_preset

    given = [x for x in (profile, params_file, preset) if x is not None]
    if len(given) > 1:
        raise ParameterError("give at most one of --profile, --params and --preset")
    if params_file is not None:
        if not Path(params_file).exists():
            if params_file in PROFILES:
                raise ParameterError(f"parameter file not found: {params_file}; did you mean "
                                     f"--profile {params_file}?")
            if params_file in PRESETS:
                raise ParameterError(f"parameter file not found: {params_file}; did you mean "
                                     f"--preset {params_file}?")
        return load_params(params_file)
    if preset is not None:
        return load_preset(preset)
    name = profile if profile is not None else default_profile
    if name not in PROFILES and Path(name).is_file():
        raise ParameterError(f"unknown profile '{name}'; did you mean --params {name}?")
    return get_profile(name)


def params_from_args(args: argparse.Namespace) -> Params:
    """The parameters a command parsed with :func:`add_params_options` asks for, with its
    ``-p`` overrides applied."""
    base = resolve_params(
        getattr(args, "profile", None), getattr(args, "params", None),
        getattr(args, "preset", None),
        default_profile=getattr(args, _DEFAULT_ATTR, DEFAULT_PROFILE),
    )
    return apply_overrides(base, getattr(args, "overrides", None) or [])
