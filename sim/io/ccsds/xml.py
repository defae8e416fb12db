"""CCSDS NDM/XML (CCSDS 505.0-B) lexed into the KVN line stream of :mod:`sim.io.ccsds.kvn`.

The XML schemas of the CDM, OEM and OPM carry the same keywords as KVN, as elements: a leaf element
``<X units="km">6655.99</X>`` is the KVN line ``X = 6655.99 [km]``, ``<COMMENT>`` a ``COMMENT`` line, and the
root's ``version`` attribute the ``CCSDS_<TYPE>_VERS`` keyword. Containers (``header``, ``body``, ``segment``,
``data``, ``stateVector`` of a CDM or OPM, ...) add nothing, except in an OEM, whose KVN has blocks:

- ``<metadata>`` of a segment becomes ``META_START`` ... ``META_STOP``;
- ``<stateVector>`` becomes one data line ``EPOCH X Y Z X_DOT Y_DOT Z_DOT [X_DDOT Y_DDOT Z_DDOT]``;
- ``<covarianceMatrix>`` becomes ``COVARIANCE_START``, ``EPOCH``, ``COV_REF_FRAME`` and the six rows of the
  lower triangle (``CX_X``; ``CY_X CY_Y``; ...), then ``COVARIANCE_STOP``.

``<USER_DEFINED parameter="P">v</USER_DEFINED>`` is ``USER_DEFINED_P = v``; an empty element is an absent
keyword (as Orekit reads it). Line numbers are those of the
XML file, so a message's errors point into it. Parsed with the standard library's expat (no DTD, no
external entities are fetched).
"""

from __future__ import annotations

from xml.parsers import expat

from sim.io.ccsds.lines import CcsdsFormatError, Line

__all__ = ["MESSAGE_TYPES", "xml_lines", "xml_message_type"]

#: Root elements of single CCSDS messages read by keepsim.
MESSAGE_TYPES = ("cdm", "oem", "opm", "omm")
_OEM_STATE = ("EPOCH", "X", "Y", "Z", "X_DOT", "Y_DOT", "Z_DOT", "X_DDOT", "Y_DDOT", "Z_DDOT")
_AXES = ("X", "Y", "Z", "X_DOT", "Y_DOT", "Z_DOT")


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1].rsplit(":", 1)[-1]


class _Element:
    __slots__ = ("tag", "attrs", "line", "text", "children")

    def __init__(self, tag: str, attrs: dict, line: int) -> None:
        self.tag, self.attrs, self.line, self.text, self.children = tag, attrs, line, [], []


def _tree(text: str, src: str) -> _Element:
    parser = expat.ParserCreate()
    root = _Element("", {}, 0)
    stack = [root]

    def start(tag, attrs):
        el = _Element(_local(tag), {_local(k): v for k, v in attrs.items()}, parser.CurrentLineNumber)
        stack[-1].children.append(el)
        stack.append(el)

    def end(_tag):
        stack.pop()

    def chars(data):
        stack[-1].text.append(data)

    def no_entities(*_args):
        raise CcsdsFormatError(src, parser.CurrentLineNumber, "XML", "entity declarations are not accepted")

    parser.StartElementHandler, parser.EndElementHandler, parser.CharacterDataHandler = start, end, chars
    parser.EntityDeclHandler = no_entities
    try:
        parser.Parse(text, True)
    except expat.ExpatError as exc:
        raise CcsdsFormatError(src, exc.lineno, "XML", f"not well-formed XML ({expat.errors.messages[exc.code]})") \
            from None
    if len(root.children) != 1:
        raise CcsdsFormatError(src, 0, "XML", "expected one root element")
    return root.children[0]


def xml_message_type(text: str) -> str | None:
    """``"cdm"``, ``"oem"``, ``"opm"``, ``"omm"`` from the root element of an XML message (the first message of
    an ``<ndm>`` combination), or None when the text is not XML or its root is none of them."""
    parser = expat.ParserCreate()
    found: list[str] = []

    def start(tag, _attrs):
        name = _local(tag).lower()
        if name != "ndm" and not found:
            found.append(name)
            raise StopIteration

    parser.StartElementHandler = start
    try:
        parser.Parse(text, True)
    except (StopIteration, expat.ExpatError):
        pass
    return found[0] if found and found[0] in MESSAGE_TYPES else None


def _leaf(el: _Element) -> Line:
    value = "".join(el.text).strip()
    key = el.tag
    if key == "USER_DEFINED" and "parameter" in el.attrs:
        key = f"USER_DEFINED_{el.attrs['parameter']}"
    unit = el.attrs.get("units")
    return Line(el.line, key, value, unit.strip() if unit else None)


def _oem_block(el: _Element, src: str, out: list[Line]) -> None:
    fields = {c.tag: c for c in el.children}
    if el.tag == "stateVector":
        names = _OEM_STATE if "X_DDOT" in fields else _OEM_STATE[:7]
        missing = [n for n in names if n not in fields]
        if missing:
            raise CcsdsFormatError(src, el.line, missing[0], "missing in an OEM stateVector")
        out.append(Line(el.line, None, " ".join("".join(fields[n].text).strip() for n in names), None))
        return
    out.append(Line(el.line, "COVARIANCE_START", "", None))
    for c in el.children:
        if c.tag in ("COMMENT", "EPOCH", "COV_REF_FRAME"):
            out.append(_leaf(c))
    for i, row in enumerate(_AXES):
        names = [f"C{row}_{col}" for col in _AXES[:i + 1]]
        missing = [n for n in names if n not in fields]
        if missing:
            raise CcsdsFormatError(src, el.line, missing[0], "missing in an OEM covarianceMatrix")
        out.append(Line(fields[names[0]].line, None, " ".join("".join(fields[n].text).strip() for n in names), None))
    out.append(Line(el.line, "COVARIANCE_STOP", "", None))


def _walk(el: _Element, src: str, oem: bool, out: list[Line]) -> None:
    for c in el.children:
        if oem and c.tag in ("stateVector", "covarianceMatrix"):
            _oem_block(c, src, out)
        elif oem and c.tag == "metadata":
            out.append(Line(c.line, "META_START", "", None))
            _walk(c, src, oem, out)
            out.append(Line(c.line, "META_STOP", "", None))
        elif c.children:
            _walk(c, src, oem, out)
        elif "".join(c.text).strip() or c.tag == "COMMENT":  # an empty element is an absent keyword
            out.append(_leaf(c))


def xml_lines(text: str, src: str, *, several: bool = False) -> list[Line]:
    """The KVN line stream (see module docstring) of one XML CDM, OEM, OPM or OMM; ``several``: of every
    message of an ``<ndm>`` document, one after the other (a catalogue of OMMs, as CelesTrak writes them)."""
    root = _tree(text, src)
    if root.tag.lower() != "ndm":
        return _message_lines(root, src)
    kids = [c for c in root.children if c.tag.lower() in MESSAGE_TYPES]
    if not kids or (len(kids) > 1 and not several):
        raise CcsdsFormatError(src, root.line, "ndm", "expected exactly one message in the <ndm> document")
    return [ln for kid in kids for ln in _message_lines(kid, src)]


def _message_lines(root: _Element, src: str) -> list[Line]:
    kind = root.tag.lower()
    if kind not in MESSAGE_TYPES:
        raise CcsdsFormatError(src, root.line, root.tag, f"root element must be one of {', '.join(MESSAGE_TYPES)}")
    version = root.attrs.get("version")
    if version is None:
        raise CcsdsFormatError(src, root.line, "version", f"missing attribute of <{root.tag}>")
    out = [Line(root.line, f"CCSDS_{kind.upper()}_VERS", version.strip(), None)]
    _walk(root, src, kind == "oem", out)
    return out
