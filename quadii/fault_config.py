"""Link faults from configuration: a scenario's ``link_faults:`` mapping and ``--fault KEY=VALUE``.

The faults themselves (:class:`link.faults.FaultConfig`, the channels) are the link's;
reading them from quadii's YAML configuration (:class:`quadii.configio.ConfigNode`, with
its one-line errors naming the file and the key) is quadii's, here.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from link.faults import (
    FAULT_KEYS,
    JITTER_DISTRIBUTIONS,
    NO_FAULTS,
    PROBABILITY_KEYS,
    FaultConfig,
    FaultConfigError,
)
from quadii.configio import ConfigNode
from quadii.errors import ConfigError

__all__ = ["faults_from_config", "parse_fault_overrides"]


def faults_from_config(node: ConfigNode, base: FaultConfig = NO_FAULTS) -> FaultConfig:
    """Read a ``link_faults:`` mapping (keys: :data:`FAULT_KEYS`); absent keys keep ``base``'s values.

    Example (scenario YAML)::

        link_faults:
          loss: 0.05                  # independent, per packet
          burst_loss_enter: 0.01      # Gilbert-Elliott bursts, mean 1/0.25 = 4 packets
          burst_loss_exit: 0.25
          delay_s: 0.02
          jitter_s: 0.005             # uniform +-5 ms (jitter_distribution: normal for a Gaussian)
          reorder: 0.01
          duplicate: 0.01
          corrupt_per_byte: 1.0e-4
          cut_at_s: 10                # link down 10 s .. 12 s (simulated time), both directions
          cut_for_s: 2
          cuts: [{at_s: 30, for_s: 0.5}]

    Raises:
        ConfigError: A key is unknown or a value out of range; the message names
            the file and the key (``scenario.yaml: link_faults.loss = 1.5: expected ...``).
    """
    values: dict[str, Any] = {}
    for name in PROBABILITY_KEYS:
        values[name] = node.number(name, getattr(base, name), minimum=0.0, maximum=1.0)
    for name in ("delay_s", "jitter_s", "cut_for_s"):
        values[name] = node.number(name, getattr(base, name), minimum=0.0, unit="s")
    values["reorder_delay_s"] = node.number("reorder_delay_s", base.reorder_delay_s, minimum=0.0,
                                            exclusive_min=True, unit="s")
    values["jitter_distribution"] = node.string("jitter_distribution", base.jitter_distribution,
                                                choices=JITTER_DISTRIBUTIONS)
    if node.raw("cut_at_s", None) is None:
        values["cut_at_s"] = base.cut_at_s
    else:
        values["cut_at_s"] = node.number("cut_at_s", minimum=0.0, unit="s")
    if node.raw("cuts", None) is None:
        values["cuts"] = base.cuts
    else:
        cuts = []
        for item in node.children("cuts"):
            cuts.append((item.number("at_s", minimum=0.0, unit="s"),
                         item.number("for_s", minimum=0.0, exclusive_min=True, unit="s")))
            item.finish()
        values["cuts"] = tuple(cuts)
    node.finish()
    try:
        return FaultConfig(**values)
    except FaultConfigError as err:
        # a rule between keys (cut_at_s needs cut_for_s, bursts need an exit probability)
        if err.value is None:
            raise node.missing(err.field, err.expected) from None
        raise node.error(err.field, err.value, err.expected) from None


def parse_fault_overrides(items: Sequence[str], base: FaultConfig = NO_FAULTS,
                          *, source: str = "--fault") -> FaultConfig:
    """Apply ``KEY=VALUE`` overrides (``quadii sim --fault``) to ``base``; the last of a key wins.

    Keys and ranges are those of :func:`faults_from_config`; ``cuts`` takes
    ``AT:FOR[,AT:FOR...]`` in seconds (``cuts=`` removes them).

    Raises:
        ConfigError: Not ``KEY=VALUE``, an unknown key or a bad value, in one line
            naming the key, e.g. ``--fault: unknown key bad: expected one of burst_loss_bad, ...``.
    """
    mapping: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not sep or not key:
            raise ConfigError(f"{source} {item!r}: expected KEY=VALUE, e.g. {source} loss=0.05 "
                              f"(keys: {', '.join(FAULT_KEYS)})")
        if key == "cuts":
            mapping[key] = _parse_cuts(value, source)
        else:
            mapping[key] = value
    return faults_from_config(ConfigNode(mapping, source), base)


def _parse_cuts(text: str, source: str) -> list[dict[str, str]]:
    cuts = []
    for piece in filter(None, (p.strip() for p in text.split(","))):
        at, sep, length = piece.partition(":")
        if not sep:
            raise ConfigError(f"{source} cuts={text}: expected AT_S:FOR_S[,AT_S:FOR_S...], e.g. cuts=10:2,30:0.5")
        cuts.append({"at_s": at.strip(), "for_s": length.strip()})
    return cuts
