"""What every command's argument parser shares: one typed config per command, settable from a
file, from a few named flags and from ``--set``, with every default listed in ``--help``.

A command's settings are ``defaults <- --config FILE <- named flags <- --set KEY=VALUE``, in
that order (:func:`command_config`). Named flags are shortcuts for one dotted key each
(``--backend`` for ``backend_name``); their help says the default the config holds, so the
defaults live only in the config class.
"""

from __future__ import annotations

import argparse
import contextlib
import contextvars
from pathlib import Path
from typing import Any, Optional

from linegraph.outdir import atomic_write_text
from linegraph.config import add_config_arguments, dump_json, format_defaults, resolve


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
    """A named flag for the dotted ``key``; it is applied only when given, and its help shows the default.

    ``type=`` converts the text to the field's type (:func:`comma_list`, :func:`int_ranges`,
    :func:`float_list` for tuples); ``action="store_const", const=True`` makes a switch.
    """
    if "choices" not in kw and kw.get("action", "store") == "store":
        kw.setdefault("metavar", flag.lstrip("-").upper())
    parser.add_argument(flag, default=None, dest=_dest(key),
                        help=f"{help} [{key}, default: {_shown(default_of(config_cls, key))}]", **kw)
    # the flag's own name, for error messages (--sweep-alpha, not the key's last part)
    parser.set_defaults(_flag_names={**(parser.get_default("_flag_names") or {}), _dest(key): flag})


def _shown(value: Any) -> str:
    """A default as the flag takes it: a tuple as a comma list (``dr,isam2``)."""
    return ",".join(map(str, value)) if isinstance(value, (tuple, list)) else str(value)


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
    """``base`` (default ``config_cls()``) <- the ``--config`` file <- the named flags given <- ``--set``,
    applied at once (:func:`linegraph.config.merge_layers`), so no flag is checked before another
    it depends on is in (``--observation-model single`` before ``--backend ekf``)."""
    names = getattr(args, "_flag_names", None) or {}
    flags = []
    for dest, value in sorted(vars(args).items()):
        if dest.startswith("flag__") and value is not None:
            key = dest[len("flag__"):].replace("__", ".")
            flags.append((_nested(key, value), names.get(dest, f"--{key.split('.')[-1].replace('_', '-')}")))
    cfg = resolve(config_cls, args, base, flags)
    if _STOP_AFTER_CONFIG.get():
        raise ConfigBuilt(cfg, args)
    return cfg


class ConfigBuilt(BaseException):
    """Raised by :func:`command_config` inside :func:`stop_after_config`: the command's config,
    built and checked, and its parsed arguments (``parsed``). A BaseException, like SystemExit,
    so that the CLI's error handling lets it through."""

    def __init__(self, config: Any, parsed: argparse.Namespace):
        super().__init__(type(config).__name__)
        self.config = config
        self.parsed = parsed


_STOP_AFTER_CONFIG: contextvars.ContextVar[bool] = contextvars.ContextVar("stop_after_config", default=False)


@contextlib.contextmanager
def stop_after_config():
    """Within it, a command stops as soon as its config is built, raising :class:`ConfigBuilt`:
    a command line is checked in full (subcommand, flags, choices, ``--config``, ``--set`` keys
    and values, the config's own checks) without running it. For tests; no flag reaches it."""
    token = _STOP_AFTER_CONFIG.set(True)
    try:
        yield
    finally:
        _STOP_AFTER_CONFIG.reset(token)


def comma_list(text: str) -> tuple[str, ...]:
    """``"dr, isam2"`` -> ``("dr", "isam2")``, empty items dropped: the ``type=`` of a list flag."""
    return tuple(part.strip() for part in text.split(",") if part.strip())


def float_list(text: str) -> tuple[float, ...]:
    """``"0.1,0.6,1.2"`` -> ``(0.1, 0.6, 1.2)``."""
    try:
        return tuple(float(v) for v in comma_list(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def int_ranges(text: str) -> tuple[int, ...]:
    """``"1-5"`` -> ``(1, 2, 3, 4, 5)``, ``"1,2,7"`` -> ``(1, 2, 7)``; ranges and single values mix (``"1-3,7"``)."""
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        try:
            out.extend(range(int(lo), int(hi) + 1) if hi else [int(lo)])
        except ValueError:
            raise argparse.ArgumentTypeError(f"bad list {text!r} (use e.g. 1-5 or 1,2,7)") from None
    return tuple(out)


def write_config(cfg: Any, folder: str | Path) -> Path:
    """``folder/config.json``: the resolved ``cfg``; ``--config`` of this file repeats the run."""
    path = Path(folder) / "config.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, dump_json(cfg))
    return path
