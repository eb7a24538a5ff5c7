"""The robot diagram as SVG, drawn from its own BPMN DI: what the page shows when bpmn-js is not installed.

bpmn-js comes from npm; a pip-only install has none. The diagram file itself
says where every shape and edge goes (``bpmndi:BPMNShape`` bounds,
``bpmndi:BPMNEdge`` waypoints), so :func:`diagram_svg` draws it in the
notation's basic forms: tasks as rounded boxes, events as circles (double
for intermediate and boundary events, thick for end events), gateways as
diamonds with their marker, sequence flows as arrows. Each shape is a
``<g class="djs-element djs-shape" data-element-id="ID">`` holding a
``<g class="djs-visual">``, the structure bpmn-js draws, so the page marks
tasks and places robot badges the same way on either drawing.
"""

from __future__ import annotations

from dataclasses import dataclass
from xml.sax.saxutils import escape, quoteattr

from lxml import etree

from cavex.errors import InvalidInput

__all__ = ["Edge", "Shape", "diagram_svg", "read_di"]

_NS = {
    "bpmn": "http://www.omg.org/spec/BPMN/20100524/MODEL",
    "bpmndi": "http://www.omg.org/spec/BPMN/20100524/DI",
    "dc": "http://www.omg.org/spec/DD/20100524/DC",
    "di": "http://www.omg.org/spec/DD/20100524/DI",
}
_CHAR = 6.2
"""Approximate width of one character at the 11 px font the labels use."""
_LINE = 13.0


@dataclass(frozen=True)
class Shape:
    """One drawn element: its id, BPMN tag (``serviceTask``), name and bounds, and where its label goes."""

    element: str
    tag: str
    name: str
    x: float
    y: float
    w: float
    h: float
    label: tuple[float, float, float, float] | None = None
    detail: str = ""
    """``parallel``/``exclusive`` for gateways, ``timer``/``error``/``signal``/``terminate`` for events."""


@dataclass(frozen=True)
class Edge:
    """One sequence flow: its id and waypoints."""

    element: str
    points: tuple[tuple[float, float], ...]


def _bounds(node: etree._Element, where: str) -> tuple[float, float, float, float]:
    b = node.find("dc:Bounds", _NS)
    if b is None:
        raise InvalidInput(where, f"shape {node.get('id')!r} has no dc:Bounds")
    try:
        return float(b.get("x")), float(b.get("y")), float(b.get("width")), float(b.get("height"))
    except (TypeError, ValueError):
        raise InvalidInput(where, f"shape {node.get('id')!r} has bounds that are not numbers") from None


def read_di(xml: str | bytes, where: str = "diagram") -> tuple[list[Shape], list[Edge]]:
    """The shapes and edges of a BPMN file's first diagram.

    Raises
    ------
    InvalidInput
        naming ``where`` if the text is not XML or has no diagram interchange (DI).
    """
    try:
        root = etree.fromstring(xml.encode("utf-8") if isinstance(xml, str) else xml)
    except etree.XMLSyntaxError as exc:
        raise InvalidInput(where, f"not XML: {exc}") from None
    elements = {el.get("id"): el for el in root.iter() if isinstance(el.tag, str) and el.get("id")}
    plane = root.find(".//bpmndi:BPMNDiagram/bpmndi:BPMNPlane", _NS)
    if plane is None:
        raise InvalidInput(where, "the diagram has no bpmndi:BPMNPlane: it cannot be drawn (no layout)")
    shapes: list[Shape] = []
    for node in plane.findall("bpmndi:BPMNShape", _NS):
        ref = node.get("bpmnElement") or ""
        el = elements.get(ref)
        tag = etree.QName(el).localname if el is not None else "unknown"
        x, y, w, h = _bounds(node, where)
        lab = node.find("bpmndi:BPMNLabel", _NS)
        label = _bounds(lab, where) if lab is not None and lab.find("dc:Bounds", _NS) is not None else None
        detail = ""
        if el is not None:
            if tag.endswith("Gateway"):
                detail = tag[: -len("Gateway")]
            for d in el:
                if isinstance(d.tag, str) and etree.QName(d).localname.endswith("EventDefinition"):
                    detail = etree.QName(d).localname[: -len("EventDefinition")]
        shapes.append(Shape(ref, tag, (el.get("name") or "") if el is not None else "", x, y, w, h, label, detail))
    edges: list[Edge] = []
    for node in plane.findall("bpmndi:BPMNEdge", _NS):
        pts = tuple((float(p.get("x", 0)), float(p.get("y", 0))) for p in node.findall("di:waypoint", _NS))
        if len(pts) >= 2:
            edges.append(Edge(node.get("bpmnElement") or "", pts))
    if not shapes:
        raise InvalidInput(where, "the diagram's plane has no shapes")
    return shapes, edges


def _wrap(text: str, width: float) -> list[str]:
    per_line = max(4, int(width / _CHAR))
    lines: list[str] = []
    line = ""
    for word in text.split():
        if line and len(line) + 1 + len(word) > per_line:
            lines.append(line)
            line = word
        else:
            line = f"{line} {word}" if line else word
    if line:
        lines.append(line)
    return lines


def _text(lines: list[str], cx: float, top: float) -> str:
    out = [f'<text x="{cx:g}" y="{top:g}" text-anchor="middle" class="djs-label">']
    for i, line in enumerate(lines):
        out.append(f'<tspan x="{cx:g}" dy="{_LINE if i else 10:g}">{escape(line)}</tspan>')
    out.append("</text>")
    return "".join(out)


def _visual(s: Shape) -> str:
    """The drawing of one shape, in its own coordinates (0, 0 at its top-left corner)."""
    w, h = s.w, s.h
    if s.tag.endswith("Gateway"):
        body = f'<polygon points="{w / 2:g},0 {w:g},{h / 2:g} {w / 2:g},{h:g} 0,{h / 2:g}" class="bpmn-gateway"/>'
        m = w / 4
        if s.detail == "parallel":
            body += f'<path d="M{w / 2:g},{m:g}V{h - m:g}M{m:g},{h / 2:g}H{w - m:g}" class="bpmn-marker"/>'
        elif s.detail == "exclusive":
            k = w * 0.32
            body += f'<path d="M{k:g},{k:g}L{w - k:g},{h - k:g}M{w - k:g},{k:g}L{k:g},{h - k:g}" class="bpmn-marker"/>'
        return body
    if s.tag.endswith("Event"):
        r = min(w, h) / 2
        cls = "bpmn-end" if s.tag == "endEvent" else "bpmn-event"
        body = f'<circle cx="{w / 2:g}" cy="{h / 2:g}" r="{r:g}" class="{cls}"/>'
        if s.tag.startswith("intermediate") or s.tag == "boundaryEvent":
            body += f'<circle cx="{w / 2:g}" cy="{h / 2:g}" r="{r - 3:g}" class="bpmn-event-inner"/>'
        if s.detail == "timer":  # a clock face: no font needed
            c, k = w / 2, r - 7
            body += (f'<circle cx="{c:g}" cy="{h / 2:g}" r="{k:g}" class="bpmn-event-inner"/>'
                     f'<path d="M{c:g},{h / 2 - k + 2:g}V{h / 2:g}H{c + k - 3:g}" class="bpmn-hands"/>')
        glyph = {"error": "\u03df", "signal": "\u25b3", "terminate": "\u25cf"}.get(s.detail)
        if glyph:
            body += f'<text x="{w / 2:g}" y="{h / 2 + 5:g}" text-anchor="middle" class="bpmn-glyph">{glyph}</text>'
        return body
    body = f'<rect x="0" y="0" width="{w:g}" height="{h:g}" rx="10" ry="10" class="bpmn-task"/>'
    if s.tag == "serviceTask":
        body += '<text x="8" y="16" class="bpmn-glyph">\u2699</text>'
    if s.name:
        lines = _wrap(s.name, w - 10)
        body += _text(lines, w / 2, h / 2 - len(lines) * _LINE / 2 - 2)
    return body


def diagram_svg(xml: str | bytes, where: str = "diagram") -> str:
    """The whole diagram as one SVG document (viewBox fitted to it, with a margin)."""
    shapes, edges = read_di(xml, where)
    xs = [s.x for s in shapes] + [p[0] for e in edges for p in e.points]
    ys = [s.y for s in shapes] + [p[1] for e in edges for p in e.points]
    xe = [s.x + s.w for s in shapes] + [s.label[0] + s.label[2] for s in shapes if s.label]
    ye = [s.y + s.h for s in shapes] + [s.label[1] + s.label[3] for s in shapes if s.label]
    m = 30.0
    x0, y0 = min(xs) - m, min(ys) - m
    width, height = max(xe + xs) - x0 + m, max(ye + ys) - y0 + m
    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" class="cavex-diagram" viewBox="{x0:g} {y0:g} {width:g} {height:g}">',
        ('<defs><marker id="cavex-arrow" viewBox="0 0 10 10" refX="10" refY="5" markerWidth="8" markerHeight="8" '
         'orient="auto-start-reverse"><path d="M0,0L10,5L0,10z" class="bpmn-arrow"/></marker></defs>'),
        '<g class="viewport">',
    ]
    for e in edges:
        pts = " ".join(f"{x:g},{y:g}" for x, y in e.points)
        out.append(f'<g class="djs-element djs-connection" data-element-id={quoteattr(e.element)}>'
                   f'<polyline points="{pts}" class="bpmn-flow" marker-end="url(#cavex-arrow)"/></g>')
    order = sorted(shapes, key=lambda s: s.tag == "boundaryEvent")  # boundary events on top of their tasks
    for s in order:
        out.append(f'<g class="djs-element djs-shape" data-element-id={quoteattr(s.element)} '
                   f'transform="translate({s.x:g},{s.y:g})"><g class="djs-visual">{_visual(s)}</g></g>')
        if s.name and not (s.tag.endswith("Task") or s.tag in ("subProcess", "callActivity")):
            lx, ly, lw, _lh = s.label if s.label else (s.x - 20, s.y + s.h + 4, s.w + 40, _LINE)
            out.append(_text(_wrap(s.name, max(lw, 60)), lx + lw / 2, ly - 2))
    out.append("</g></svg>")
    return "".join(out)
