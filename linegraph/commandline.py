"""What every command's argument parser shares: one typed config per command, settable from a
file, from a few named flags and from ``--set``, with every default listed in ``--help``.

A command's settings are ``defaults <- --config FILE <- named flags <- --set KEY=VALUE``, in
that order (:func:`command_config`). Named flags are shortcuts for one dotted key each
(``--backend`` for ``backend_name``); their help says the default the config holds, so the
defaults live only in the config class.
"""

from __future__ import annotations

import argparse
from typing import Any, Optional

from linegraph.config import add_config_arguments, apply_overrides, format_defaults, load_config_file, merge


def command_parser(prog: str, description: str, config_cls: Optional[type] = None) -> argparse.ArgumentParser:
    """An argparse parser with ``--config`` / ``--set`` and, as its epilog, every default of ``config_cls``."""
    p = argparse.ArgumentParser(prog=prog, description=description, formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=None if config_cls is None else format_defaults(config_cls))
    if config_cls is not None:
        add_config_arguments(p)
    return p


def default_of(config_cls: type, key: str) -> Any:
    """The default of the dotted ``key`` in ``config_cls``."""
    value: Any = config_cls()
    for part in key.split("."):
        value = getattr(value, part)
    return value


def add_flag(parser: argparse.ArgumentParser, flag: str, config_cls: type, key: str, help: str, **kw) -> None:
    """A named flag for the dotted ``key``; it is applied only when given, and its help shows the default."""
    if "choices" not in kw:
        kw.setdefault("metavar", flag.lstrip("-").upper())
    parser.add_argument(flag, default=None, dest=_dest(key),
                        help=f"{help} [{key}, default: {default_of(config_cls, key)}]", **kw)


def _dest(key: str) -> str:
    return "flag__" + key.replace(".", "__")


def _nested(key: str, value: Any) -> dict:
    out: dict = {}
    node = out
    parts = key.split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value
    return out


def command_config(config_cls: type, args: argparse.Namespace, base: Any = None):
    """``base`` (default ``config_cls()``) <- the ``--config`` file <- the named flags given <- ``--set``."""
    cfg = config_cls() if base is None else base
    if getattr(args, "config", None):
        cfg = merge(cfg, load_config_file(args.config), where=str(args.config))
    for dest, value in sorted(vars(args).items()):
        if dest.startswith("flag__") and value is not None:
            key = dest[len("flag__"):].replace("__", ".")
            cfg = merge(cfg, _nested(key, value), where=f"--{key.split('.')[-1].replace('_', '-')}")
    return apply_overrides(cfg, getattr(args, "set", None) or [])
