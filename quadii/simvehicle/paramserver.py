"""The vehicle side of the MAVLink parameter protocol, over a table of :class:`ParamSpec`.

PARAM_REQUEST_LIST -> every PARAM_VALUE in table order; PARAM_REQUEST_READ (by name, or by
index >= 0) -> its PARAM_VALUE; PARAM_SET -> the PARAM_VALUE echo with the value now held (the
ground's confirmation). A value out of range (or not finite) is not taken: the echo carries
the old value and a warning text says why. Unknown names get no answer. Integer types are
rounded and sent as their value cast to a float (ArduPilot's way). No I/O.
"""

from __future__ import annotations

from link.messages import ParamRequestList, ParamRequestRead, ParamSet, ParamValue
from quadii.simvehicle.params import ParamSpec


class ParamServer:
    """Holds the values (``values``, by name) and answers the parameter messages."""

    def __init__(self, specs: list[ParamSpec]) -> None:
        self.specs: dict[str, ParamSpec] = {s.name: s for s in specs}
        self.values: dict[str, float] = {s.name: s.default for s in specs}
        self._names = list(self.values)

    def on_request(self, m: ParamRequestList | ParamRequestRead) -> list[ParamValue]:
        """The PARAM_VALUEs answering a LIST or READ request."""
        if isinstance(m, ParamRequestList):
            return [self.value_message(name) for name in self._names]
        name = m.param_id if m.param_index < 0 else self._name(m.param_index)
        return [self.value_message(name)] if name in self.values else []

    def on_set(self, m: ParamSet) -> tuple[list[ParamValue], str]:
        """(the echo, a warning text or '') for a PARAM_SET; the value is held when acceptable."""
        spec = self.specs.get(m.param_id)
        if spec is None:
            return [], ""
        text = ""
        if spec.accepts(m.value):
            self.values[m.param_id] = spec.stored(m.value)
        else:
            text = f"{m.param_id}: {m.value} out of range"
        return [self.value_message(m.param_id)], text

    def value_message(self, name: str) -> ParamValue:
        names = self._names
        return ParamValue(param_id=name, value=self.values[name], param_type=self.specs[name].param_type,
                          param_count=len(names), param_index=names.index(name))

    def _name(self, index: int) -> str:
        return self._names[index] if 0 <= index < len(self._names) else ""
