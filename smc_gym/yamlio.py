"""The project's one YAML reader and writer (scenario files, training configs, run folders).

Reading is PyYAML's safe loader (plain data only: ``!!python/*`` and every other non-standard
tag is refused) with three more limits:

* no anchors and no aliases (``&a``, ``*a``, and so no ``<<`` merge keys): an alias chain
  expands to a value exponentially larger than the file (a 437-byte file can build a
  351-million-character string), so the composer refuses the first anchor or alias;
* at most :data:`MAX_BYTES` bytes per file and :data:`MAX_DEPTH` levels of nesting;
* numbers in exponent form that YAML 1.1 reads as strings (``1e-3``, ``5E+2``, ``1.5e5``)
  are read as floats (as YAML 1.2 does); a quoted ``'1e-3'`` stays a string.

Every failure is a :class:`~smc_gym.errors.ConfigError` that names the file (or the source
given) with the line and column. Writing (:func:`dump_yaml`) never emits anchors or aliases
(a value shared twice is written twice) and quotes strings the reader would take for numbers,
so that whatever the project writes, it reads back equal.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml
from yaml.events import AliasEvent

from smc_gym.errors import ConfigError

MAX_BYTES = 256 * 1024  # a scenario or config file is a few kB (pure-Python PyYAML reads ~100 kB/s)
MAX_DEPTH = 100  # nesting levels of sequences/mappings

_FLOAT_TAG = "tag:yaml.org,2002:float"
# floats in exponent form that YAML 1.1 reads as strings: no dot (1e-3, -2E5) or an unsigned
# exponent (1.5e5, .5e3); 1.1 itself only has the dotted form with a signed exponent (1.0e-3)
_EXP_FLOAT = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9][0-9_]*)[eE][-+]?[0-9]+$")


class SafeLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` refusing anchors, aliases and deep nesting (see the module doc)."""

    def __init__(self, stream: Any, source: str = "<string>") -> None:
        super().__init__(stream)
        self.name = source  # marks (line/column in error messages) name the file
        self._depth = 0

    def fetch_flow_collection_start(self, TokenClass):
        # refuse deep [ / { nesting while scanning: the scanner keeps a possible key per open
        # bracket and rescans them all per token, quadratic in the depth
        if self.flow_level >= MAX_DEPTH:
            raise yaml.scanner.ScannerError(
                None, None, f"nesting deeper than {MAX_DEPTH} levels is not allowed", self.get_mark()
            )
        super().fetch_flow_collection_start(TokenClass)

    def compose_node(self, parent, index):
        if self.check_event(AliasEvent):
            event = self.get_event()
            raise yaml.composer.ComposerError(
                None, None,
                f"found alias *{event.anchor}: YAML anchors and aliases are not allowed here "
                "(write the value out in full)", event.start_mark,
            )
        event = self.peek_event()
        if getattr(event, "anchor", None) is not None:
            raise yaml.composer.ComposerError(
                None, None,
                f"found anchor &{event.anchor}: YAML anchors and aliases are not allowed here "
                "(write the value out in full)", event.start_mark,
            )
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise yaml.composer.ComposerError(
                    None, None, f"nesting deeper than {MAX_DEPTH} levels is not allowed", event.start_mark
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


class SafeDumper(yaml.SafeDumper):
    """``yaml.SafeDumper`` that never writes anchors/aliases; quotes strings like ``1e-3``."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


for _cls in (SafeLoader, SafeDumper):
    _cls.add_implicit_resolver(_FLOAT_TAG, _EXP_FLOAT, list("-+.0123456789"))


def load_yaml(text: str, source: str = "<string>") -> Any:
    """Parse one YAML document from ``text``; errors are ConfigErrors naming ``source``."""
    if len(text) > MAX_BYTES:
        raise ConfigError(f"{source}: YAML text of {len(text)} characters is larger than the limit of {MAX_BYTES}")
    loader = SafeLoader(text, source)
    try:
        return loader.get_single_data()
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: invalid YAML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{source}: invalid YAML: nested too deeply") from None
    finally:
        loader.dispose()


def load_yaml_file(path: str | Path, *, missing_ok: bool = False) -> Any:
    """Read and parse a YAML file (see :func:`load_yaml`); errors name the file."""
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            raw = fh.read(MAX_BYTES + 1)
    except FileNotFoundError:
        raise ConfigError(f"YAML file {str(p)!r} not found") from None
    except OSError as exc:
        raise ConfigError(f"YAML file {str(p)!r} cannot be read: {exc}") from None
    if len(raw) > MAX_BYTES:
        raise ConfigError(f"{p}: YAML file larger than the limit of {MAX_BYTES} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: YAML file is not UTF-8 text: {exc}") from None
    return load_yaml(text, str(p))


def dump_yaml(data: Any, **kwargs: Any) -> str:
    """YAML text of plain data without anchors/aliases (``sort_keys`` etc. as ``yaml.dump``)."""
    try:
        return yaml.dump(data, Dumper=SafeDumper, **kwargs)
    except RecursionError:
        raise ConfigError("cannot write YAML: the data refers to itself") from None
